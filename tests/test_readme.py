"""The README's examples run and print what the README says they print."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def _examples() -> list[tuple[str, str | None]]:
    """(statement, printed value or None) for each line of the python blocks."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    pairs = []
    for block in blocks:
        lines = block.splitlines()
        k = 0
        while k < len(lines):
            code = lines[k].split("  # ")[0].rstrip()
            k += 1
            shown = []
            while k < len(lines) and lines[k].startswith("# "):
                shown.append(lines[k][2:])
                k += 1
            if code:
                pairs.append((code, "\n".join(shown) if shown else None))
    return pairs


def test_readme_examples_print_what_they_say():
    examples = _examples()
    assert sum(shown is not None for _, shown in examples) >= 7
    namespace: dict = {}
    with np.printoptions():  # the README sets its own print options
        for code, shown in examples:
            if shown is None:
                exec(code, namespace)
            else:
                assert repr(eval(code, namespace)) == shown, code


def _demo_rows() -> list[str]:
    """The stage rows the README quotes from ``skyscale demo``."""
    text = README.read_text()
    block = text[text.index("`skyscale demo` fits") :]
    block = re.search(r"```\n(.*?)```", block, flags=re.S).group(1)
    return [line for line in block.splitlines() if "|" in line and "truth" not in line]


@pytest.mark.slow
def test_readme_demo_rows_are_what_the_demo_prints(tmp_path, capsys):
    # the README's first command, ``skyscale demo``, as the shell starts it
    from cosim.cli import main

    assert main(["demo", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert (tmp_path / "results.csv").is_file()
    rows = _demo_rows()
    assert rows
    for row in rows:
        assert row in lines, row
