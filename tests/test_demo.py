"""``skyscale demo``: the paper's six runs, tables and figures (cosim.demo)."""

from __future__ import annotations

import csv
import dataclasses
import time

import numpy as np
import pytest

from cosim import paper_series
from cosim.cli import main
from cosim.demo import (
    TABLE_ONE_COLUMNS,
    demo_series,
    format_targets,
    load_changes,
    run_demo,
)
from cosim.evaluation import StageResult

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RUNS = ("A0-90", "A45-45", "A90-0", "B-horizontal", "B-vertical", "C")


def _rows(path):
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One quick demo through the API (the CLI runs the full one in
    test_readme.py), and the wall-clock time around the call [s], which must
    contain the demo's own account of it.
    """
    api_dir = tmp_path_factory.mktemp("api")
    lines: list[str] = []
    started = time.perf_counter()
    result = run_demo(api_dir, quick=True, progress=lines.append)
    elapsed = time.perf_counter() - started
    return result, api_dir, lines, elapsed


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
    result, api_dir, lines, elapsed = demo
    # the demo times itself from inside the call: within what the caller saw
    assert 0 < result.seconds <= elapsed
    names = ["results.csv", "table_one.csv", "summary.csv"]
    names += [f"figure_{run}.png" for run in RUNS]
    for name in names:
        path = api_dir / name
        assert path.is_file(), path
        assert path.stat().st_size > 0, path
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_MAGIC, path
    assert sorted(p.name for p in result.files) == sorted(names)
    assert any(line.startswith("[3/6] A90-0: simulated 16 s in") for line in lines)


@pytest.mark.slow
def test_results_csv_has_every_estimator_on_every_stage(demo):
    result, api_dir, *_ = demo
    header, rows = _rows(api_dir / "results.csv")
    assert header[:3] == ["run", "stage", "estimator"]
    assert "truth_kg" in header and "settling_time_s" in header  # units named
    assert all(r["settling_time_s"] == "" for r in rows if r["stage"] == "no load")
    assert all(len(r["mean_kg"].split(".")[-1]) <= 4 for r in rows if r["mean_kg"])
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


#: [kg] per Table I row (0, 138, 273, 360 g): how far the quick demo's running average
#: of 20 may be from the paper's. The statistic is the mean of the running average over
#: the settled part of a 4 s stage of A0-90 (the last 2 s, evaluate's skip); the paper's
#: algorithm does not use the fitted calibration, so only the run's simulation seed
#: moves it (the sensor noise and the reads' timing). Its seed-to-seed spread s (sample
#: std) was measured by simulating that run for seeds 0–29 (``python
#: benchmarks/table_one_spread.py``): the mean m over the seeds was 9.6, 131.9, 267.9
#: and 353.0 g, s = 1.61, 0.33, 1.41 and 1.25 g (a servo hunting at the loop's rate is
#: read at random phases). Tolerance = |paper − m| + 4 s (4 s: any seed's value, near
#: normal, stays inside), rounded up to the gram: 3.7 + 6.4 = 10.1 → 11, 1.1 + 1.3 = 2.4
#: → 3, 0.2 + 5.6 = 5.8 → 6 and 2.7 + 5.0 = 7.7 → 8 g. The quick and full runs do not
#: agree (the empty row reads 13.3 g on the full 10 s stages): these tolerances hold for
#: the quick demo only.
TABLE_ONE_TOLERANCE = (0.011, 0.003, 0.006, 0.008)


@pytest.mark.slow
def test_table_one_running_averages_match_the_paper(demo):
    # The servo models were tuned to the paper's Table I: the simulated paper
    # algorithm reproduces its running averages, each row to its tolerance.
    result, *_ = demo
    assert len(result.table_one) == len(TABLE_ONE_TOLERANCE)
    for row, tolerance in zip(result.table_one, TABLE_ONE_TOLERANCE, strict=True):
        assert abs(row["sim_runavg20"] - row["paper_runavg20"]) < tolerance, row


@pytest.mark.slow
def test_targets_count_every_stage_and_each_load_change(demo):
    _, api_dir, *_, lines, _ = demo
    _, rows = _rows(api_dir / "summary.csv")
    batch = sum(float(r["batch_over_paper"]) <= 1 / 3 for r in rows)
    online = sum(float(r["online_over_paper"]) <= 1 / 3 for r in rows)
    text = next(line for line in lines if line.startswith("Targets"))
    assert f"batch {batch}/{len(rows)} stages, online {online}/{len(rows)}" in text
    # series A adds three loads at each of three poses, series C one; B none
    assert "/10 load changes" in text


def _stage(estimator, stage, error, std):
    """A stage of 0.2 kg, estimated ``error`` [kg] off with std ``std`` [kg]."""
    return StageResult(
        run="run",
        stage=stage,
        estimator=estimator,
        truth=0.2,
        mean=0.2 + error,
        error=error,
        rel_error=error / 0.2,
        std_direct=np.nan,
        std_settled=np.nan,
        settling_time=0.0,
        reported_std=std,
        crb_std=0.001,
    )


def test_the_targets_count_an_honest_sigma_and_a_miss_where_nan():
    # three stages, each with the paper's error 30 mg: batch at 1.9σ, 2.5σ
    # and NaN, online at 1σ, 2.1σ and 3σ; every error under a third of 30
    results = []
    for k, (b, o) in enumerate([(1.9, 1.0), (2.5, 2.1), (np.nan, 3.0)]):
        results.append(_stage("paper", f"s{k}", 0.03, np.nan))
        results.append(_stage("batch", f"s{k}", 0.001 * b, 0.001))
        results.append(_stage("online", f"s{k}", 0.001 * o, 0.001))
    text = format_targets(results)
    assert "batch 1/3 stages, online 1/3)" in text  # within 2σ
    assert "batch 2/3 stages, online 3/3" in text  # ⅓ of the paper's; NaN misses


def test_a_load_change_is_a_new_mass_within_one_run():
    masses = [("A", 0.0), ("A", 0.1), ("A", 0.1), ("B", 0.2), ("B", 0.0), ("A", 0.2)]
    rows = [
        {"run": run, "stage": str(i), "truth_kg": mass}
        for i, (run, mass) in enumerate(masses)
    ]
    # B's first stage is no change (nothing before it in B); A's last is,
    # against A's last mass seen (0.1 kg), not B's
    assert [r["stage"] for r in load_changes(rows)] == ["1", "4", "5"]


def test_demo_command_passes_quick_and_seed_on(monkeypatch, tmp_path):
    import cosim.demo

    seen = {}

    def record(out_dir, *, quick=False, seed=0, progress=print):
        seen.update(out=out_dir, quick=quick, seed=seed)
        return cosim.demo.DemoResult([], [], [], 0.0)

    monkeypatch.setattr(cosim.demo, "run_demo", record)
    assert main(["demo", "--quick", "--seed", "7", "--out", str(tmp_path)]) == 0
    assert seen == {"out": str(tmp_path), "quick": True, "seed": 7}
