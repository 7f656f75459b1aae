"""The README's and docs/usage.md's examples run and print what they say; the
demo rows docs/paper_experiments.md quotes are what `skyscale demo` prints."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: The pages whose examples run, each in a namespace of its own.
PAGES = (README, ROOT / "docs" / "usage.md")
#: Where the demo's rows are quoted.
EXPERIMENTS = ROOT / "docs" / "paper_experiments.md"


def _examples(page: Path) -> list[tuple[str, str | None]]:
    """(statement, printed value or None) for each line of the python blocks."""
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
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


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_readme_examples_print_what_they_say(page):
    examples = _examples(page)
    assert sum(shown is not None for _, shown in examples) >= 3
    namespace: dict = {}
    with np.printoptions():  # the README sets its own print options
        for code, shown in examples:
            if shown is None:
                exec(code, namespace)
            else:
                assert repr(eval(code, namespace)) == shown, code


def _demo_rows() -> list[str]:
    """The stage rows the docs quote from ``skyscale demo``."""
    text = EXPERIMENTS.read_text()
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
