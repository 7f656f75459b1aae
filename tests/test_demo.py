"""``skyscale demo``: the paper's six runs, tables and figures (cosim.demo)."""

from __future__ import annotations

import csv
import dataclasses

import pytest

from cosim.cli import main
from cosim.demo import TABLE_ONE_COLUMNS, demo_series, run_demo
from cosim.evaluation import StageResult
from cosim.scenarios import paper_series

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RUNS = ("A0-90", "A45-45", "A90-0", "B-horizontal", "B-vertical", "C")


def _rows(path):
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One quick demo through the API and one through the CLI (same seed)."""
    api_dir = tmp_path_factory.mktemp("api")
    cli_dir = tmp_path_factory.mktemp("cli")
    lines: list[str] = []
    result = run_demo(api_dir, quick=True, progress=lines.append)
    status = main(["demo", "--quick", "--out", str(cli_dir)])
    return result, api_dir, cli_dir, status, lines


def test_quick_runs_are_the_paper_runs_shortened():
    quick, full = demo_series(quick=True), paper_series()
    assert list(quick) == list(full) == list(RUNS)
    for name, scenario in quick.items():
        stages, reference = scenario.stages, full[name].stages
        assert [s.name for s in stages] == [s.name for s in reference]
        for s, r in zip(stages, reference, strict=True):
            assert s.duration < r.duration
            assert dataclasses.replace(s, duration=r.duration) == r
        assert (scenario.name, scenario.rate) == (full[name].name, full[name].rate)


def test_unwritable_out_is_exit_2(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    assert main(["demo", "--quick", "--out", str(blocker / "sub")]) == 2
    assert "skyscale:" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_writes_every_file(demo):
    result, api_dir, cli_dir, status, lines = demo
    assert status == 0
    assert result.seconds > 0
    names = ["results.csv", "table_one.csv", "summary.csv"]
    names += [f"figure_{run}.png" for run in RUNS]
    for directory in (api_dir, cli_dir):
        for name in names:
            path = directory / name
            assert path.is_file(), path
            assert path.stat().st_size > 0, path
            if name.endswith(".png"):
                assert path.read_bytes()[:8] == PNG_MAGIC, path
    assert sorted(p.name for p in result.files) == sorted(names)
    assert any(line.startswith("[3/6] A90-0: simulated 16 s in") for line in lines)
    # same seed, same numbers, whichever way the demo is started
    assert (api_dir / "results.csv").read_text() == (
        cli_dir / "results.csv"
    ).read_text()


@pytest.mark.slow
def test_results_csv_has_every_estimator_on_every_stage(demo):
    result, api_dir, *_ = demo
    header, rows = _rows(api_dir / "results.csv")
    assert header == [f.name for f in dataclasses.fields(StageResult)]
    n_stages = sum(len(s.stages) for s in demo_series(quick=True).values())
    assert len(rows) == len(result.results) == 3 * n_stages
    seen = {(r["run"], r["stage"], r["estimator"]) for r in rows}
    for run, scenario in demo_series(quick=True).items():
        for stage in scenario.stages:
            for estimator in ("paper", "batch", "online"):
                assert (run, stage.name, estimator) in seen


@pytest.mark.slow
def test_table_one_csv(demo):
    result, api_dir, *_ = demo
    header, rows = _rows(api_dir / "table_one.csv")
    assert header == list(TABLE_ONE_COLUMNS)
    assert len(rows) == len(result.table_one) == 4
    assert [float(r["object_kg"]) for r in rows] == [0.0, 0.138, 0.273, 0.360]
    _, summary = _rows(api_dir / "summary.csv")
    assert len(summary) == len(result.results) // 3


@pytest.mark.slow
def test_table_one_running_averages_match_the_paper(demo):
    # The servo models were tuned to the paper's Table I on its 10 s stages.
    # The quick demo's stages are 4 s, of which the last 2 s are averaged
    # (evaluate's skip): the running average of 20 has settled by then (its
    # time constant is about 0.4 s at 50 Hz), so the mean is the same level,
    # only over fewer samples; the same 0.015 kg tolerance holds.
    result, *_ = demo
    for row in result.table_one:
        assert abs(row["sim_runavg20"] - row["paper_runavg20"]) < 0.015, row
