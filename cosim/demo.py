"""The paper's six runs, every estimator, tables and figures: :func:`run_demo`.

``skyscale demo`` calls it. It fits the servo calibration on separate runs,
simulates each of the paper's runs (:func:`cosim.scenarios.paper_series`),
evaluates the paper's algorithm and skyscale's batch and online estimators on
every stage (:func:`cosim.evaluation.evaluate`), and writes ``results.csv``,
``table_one.csv`` (the paper's Table I next to the simulated one),
``summary.csv`` and one figure per run like the paper's Figures 6–9.
"""

from __future__ import annotations

import csv
import math
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from dynamics import ArmModel
from dynamics.atomic_file import atomic_write
from estimator import PaperRun, PayloadEstimate, Recording

from .evaluation import StageResult, estimate_runs, evaluate, fit_calibration
from .figures import plot_run
from .scenario import Scenario
from .scenarios import paper_series
from .servo_model import paper_servos
from .simulation import simulate

#: Stage length of the quick runs [s]: series A and C, series B.
QUICK_STAGE = 4.0
QUICK_STAGE_B = 5.0
#: The paper's Table I (series A, POS(0, 90)); per object [kg]: running
#: average of 20 samples [kg], its relative error [-] (n/a: NaN), std of the
#: direct mass [kg], std of the running average of 20 samples [kg].
PAPER_TABLE_ONE = (
    (0.0, 0.0059, math.nan, 0.0472, 0.0096),
    (0.138, 0.1308, 0.0528, 0.0019, 0.0006),
    (0.273, 0.2681, 0.0179, 0.0006, 0.0125),
    (0.360, 0.3557, 0.0120, 0.0080, 0.0015),
)
#: Online settling target after a load change [s] (issue 4).
SETTLING_TARGET = 0.2
#: The run Table I reports.
TABLE_ONE_RUN = "A0-90"
#: Columns of table_one.csv: masses and stds [kg], relative errors [-].
TABLE_ONE_COLUMNS = tuple(
    "object_kg paper_runavg20 sim_runavg20 paper_rel_error sim_rel_error "
    "paper_std_direct sim_std_direct paper_std_runavg20 sim_std_runavg20".split()
)
#: Columns of summary.csv: masses and errors [kg], ratios [-], settling [s].
SUMMARY_COLUMNS = tuple(
    "run stage truth_kg paper_error_kg batch_error_kg online_error_kg "
    "batch_over_paper online_over_paper online_settling_s".split()
)


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` computed and wrote.

    Attributes:
        results: Every estimator on every stage of every run.
        files: The files written (CSV tables, then the figures).
        table_one: Rows of ``table_one.csv``: column name → value
            (:data:`TABLE_ONE_COLUMNS`; masses and stds [kg], errors [-]).
        seconds: Wall-clock time of the whole demo [s].
    """

    results: list[StageResult]
    files: list[Path]
    table_one: list[dict[str, float]]
    seconds: float


def demo_series(quick: bool = False) -> dict[str, Scenario]:
    """The paper's six runs; ``quick``: the same runs with shorter stages.

    Quick stages last :data:`QUICK_STAGE` s (series A, C) and
    :data:`QUICK_STAGE_B` s (series B) instead of
    :func:`~cosim.scenarios.paper_series`' defaults.
    """
    if not quick:
        return paper_series()
    return paper_series(stage_a=QUICK_STAGE, stage_b=QUICK_STAGE_B, stage_c=QUICK_STAGE)


def table_one(results: list[StageResult]) -> list[dict[str, float]]:
    """The paper's Table I next to the simulated paper algorithm on A0-90.

    The relative errors are magnitudes ``|mean − truth| / truth``, as the
    paper reports them (NaN for no load).

    Raises:
        ValueError: ``results`` has no paper row for one of Table I's objects.
    """
    rows = []
    for obj, avg, rel, std_direct, std_avg in PAPER_TABLE_ONE:
        sim = [
            r
            for r in results
            if r.run == TABLE_ONE_RUN
            and r.estimator == "paper"
            and abs(r.truth - obj) < 1e-9
        ]
        if not sim:
            raise ValueError(f"no paper estimate of {obj} kg in run {TABLE_ONE_RUN}")
        s = sim[0]
        values = (obj, avg, s.mean, rel, abs(s.rel_error), std_direct, s.std_direct)
        values += (std_avg, s.std_settled)
        rows.append(dict(zip(TABLE_ONE_COLUMNS, values, strict=True)))
    return rows


def _ratio(error: float, reference: float) -> float:
    return abs(error) / abs(reference) if reference != 0 else math.inf


def summary(results: list[StageResult]) -> list[dict[str, object]]:
    """Per run and stage: skyscale's errors relative to the paper's [-].

    ``batch_over_paper`` = |batch error| / |paper error| (below 1: skyscale
    is closer), likewise ``online_over_paper``; ``online_settling_s`` [s].
    """
    by_key = {(r.run, r.stage, r.estimator): r for r in results}
    rows = []
    for r in results:
        if r.estimator != "paper":
            continue
        batch = by_key[(r.run, r.stage, "batch")]
        online = by_key[(r.run, r.stage, "online")]
        values = (r.run, r.stage, r.truth, r.error, batch.error, online.error)
        values += (_ratio(batch.error, r.error), _ratio(online.error, r.error))
        values += (online.settling_time,)
        rows.append(dict(zip(SUMMARY_COLUMNS, values, strict=True)))
    return rows


#: results.csv: StageResult field → (column, with its unit; decimals: what
#: the value is known to: 0.1 g for masses, 10 ms for times).
RESULT_COLUMNS = {
    "run": ("run", None),
    "stage": ("stage", None),
    "estimator": ("estimator", None),
    "truth": ("truth_kg", 4),
    "mean": ("mean_kg", 4),
    "error": ("error_kg", 4),
    "rel_error": ("rel_error", 4),
    "std_direct": ("std_direct_kg", 5),
    "std_settled": ("std_settled_kg", 5),
    "settling_time": ("settling_time_s", 2),
    "reported_std": ("reported_std_kg", 5),
    "crb_std": ("crb_std_kg", 5),
}


def result_rows(results: list[StageResult]) -> list[dict]:
    """results.csv's rows: units in the column names, values rounded to
    their precision, blank where there is none (NaN), and the settling time
    blank where the stage's load did not change from the one before."""
    rows, previous = [], {}
    for r in results:
        row = {}
        for name, (column, decimals) in RESULT_COLUMNS.items():
            value = getattr(r, name)
            if decimals is not None:
                value = (
                    "" if not math.isfinite(value) else round(float(value), decimals)
                )
            row[column] = value
        key = (r.run, r.estimator)
        if previous.get(key, 0.0) == r.truth:  # no load change: nothing to settle
            row["settling_time_s"] = ""
        previous[key] = r.truth
        rows.append(row)
    return rows


def _write_csv(path: Path, columns, rows) -> Path:
    with atomic_write(path, newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(rows)
    return path


def format_results(results: list[StageResult]) -> str:
    """Fixed-width table of every stage: masses, errors and stds [kg], settling [s].

    σ: the estimator's own std (batch, online); CRB: the Cramér–Rao bound.
    """
    head = (
        f"{'run':<13}{'stage':<9}{'truth':>7} |{'paper':>8}{'err':>8} |"
        f"{'batch':>8}{'err':>8}{'σ':>8} |{'online':>8}{'err':>8}{'σ':>8}"
        f"{'settle':>7} |{'CRB':>8}"
    )
    lines = ["Per stage: masses, errors, stds [kg]; settling [s]", head]
    lines.append("-" * len(head))
    by_key = {(r.run, r.stage, r.estimator): r for r in results}
    for r in results:
        if r.estimator != "paper":
            continue
        b = by_key[(r.run, r.stage, "batch")]
        o = by_key[(r.run, r.stage, "online")]
        lines.append(
            f"{r.run:<13}{r.stage:<9}{r.truth:7.4f} |{r.mean:8.4f}{r.error:+8.4f} |"
            f"{b.mean:8.4f}{b.error:+8.4f}{b.reported_std:8.5f} |"
            f"{o.mean:8.4f}{o.error:+8.4f}{o.reported_std:8.5f}"
            f"{o.settling_time:7.2f} |{r.crb_std:8.5f}"
        )
    return "\n".join(lines)


def format_table_one(rows: list[dict[str, float]]) -> str:
    """Fixed-width Table I: the paper's value / the simulated one."""
    pairs = ("runavg20", "rel_error", "std_direct", "std_runavg20")
    head = f"{'object [kg]':<12}" + "".join(f"{p + ' paper/sim':>26}" for p in pairs)
    lines = [f"Table I ({TABLE_ONE_RUN}): the paper's values / simulated", head]
    for row in rows:
        cells = "".join(
            f"{row['paper_' + p]:>13.4f}{row['sim_' + p]:>13.4f}" for p in pairs
        )
        lines.append(f"{row['object_kg']:<12.3f}{cells}")
    return "\n".join(lines)


def load_changes(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    """The :func:`summary` rows that start with a load change.

    A load change is a stage whose payload mass differs from the one before
    it in the same run (``rows`` in each run's stage order).
    """
    changes = []
    previous = {}  # run → the payload mass of its last stage seen [kg]
    for r in rows:
        if r["run"] in previous and r["truth_kg"] != previous[r["run"]]:
            changes.append(r)
        previous[r["run"]] = r["truth_kg"]
    return changes


def target_counts(results: list[StageResult]) -> dict[str, float]:
    """The targets as counts over ``results`` (each run's stages in order).

    Keys: ``stages``; ``batch`` and ``online``, the stages whose error is at
    most ⅓ of the paper algorithm's (:func:`summary`); ``batch_2σ`` and
    ``online_2σ``, the stages whose error lies within twice the std that
    estimator reports (not a target: is its uncertainty honest?);
    ``changes``, the :func:`load_changes`; ``settled``, those after which
    the online estimate settles to 5 % within :data:`SETTLING_TARGET`;
    ``median_settling`` [s] over them (never settling counts as ∞). A NaN
    error or std counts as a miss.
    """
    rows = summary(results)
    counts: dict[str, float] = {"stages": len(rows)}
    for label in ("batch", "online"):
        counts[label] = sum(r[f"{label}_over_paper"] <= 1 / 3 for r in rows)
        counts[f"{label}_2σ"] = sum(
            abs(r.error) <= 2 * r.reported_std for r in results if r.estimator == label
        )
    settling = [r["online_settling_s"] for r in load_changes(rows)]
    settling = [math.inf if math.isnan(x) else x for x in settling]
    counts["changes"] = len(settling)
    counts["settled"] = sum(x <= SETTLING_TARGET for x in settling)
    counts["median_settling"] = statistics.median(settling) if settling else math.nan
    return counts


def format_targets(results: list[StageResult]) -> str:
    """The :func:`target_counts` of ``results`` as lines of text."""
    c = target_counts(results)
    n = c["stages"]
    return "\n".join(
        [
            "Targets",
            f"  error ≤ ⅓ of the paper's: batch {c['batch']}/{n} stages, "
            f"online {c['online']}/{n}",
            f"  online settling to 5 % within {SETTLING_TARGET} s: "
            f"{c['settled']}/{c['changes']} load changes "
            f"(median {c['median_settling']:.2f} s)",
            f"  (error within 2σ of its own std: batch {c['batch_2σ']}/{n} "
            f"stages, online {c['online_2σ']}/{n})",
        ]
    )


def evaluate_series(
    arm: ArmModel,
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], object] = print,
) -> Iterator[
    tuple[
        str,
        Scenario,
        Recording,
        tuple[PaperRun, list[PayloadEstimate]],
        list[StageResult],
    ]
]:
    """What the demo evaluates: the paper's runs, one by one.

    Fits the servo calibration on runs seeded ``1000 + seed``, then
    simulates run i of :func:`demo_series` (``quick``) with seed ``seed + i``
    and the paper's servos. Yields, per run, its name, its scenario, the
    recording, :func:`~cosim.evaluation.estimate_runs` of it and its
    :func:`~cosim.evaluation.evaluate` rows; ``progress`` is told of the
    calibration and of each run's simulation time.
    """
    servos = paper_servos()
    progress(f"fitting the servo calibration on separate runs (seed {1000 + seed})")
    calibration = fit_calibration(arm, servos, seed=1000 + seed)
    runs = demo_series(quick)
    for i, (name, scenario) in enumerate(runs.items()):
        t0 = time.perf_counter()
        rec = simulate(scenario, arm, servos, seed=seed + i)
        progress(
            f"[{i + 1}/{len(runs)}] {name}: simulated {scenario.duration:g} s "
            f"in {time.perf_counter() - t0:.1f} s"
        )
        estimates = estimate_runs(rec, arm, calibration)
        with warnings.catch_warnings():
            # a stage the online filter gates throughout is NaN in the tables
            warnings.simplefilter("ignore", RuntimeWarning)
            results = evaluate(name, scenario, rec, arm, calibration, runs=estimates)
        yield name, scenario, rec, estimates, results


def run_demo(
    out_dir,
    *,
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], object] = print,
) -> DemoResult:
    """Simulate and evaluate the paper's six runs; write tables and figures.

    Args:
        out_dir: Directory for ``results.csv``, ``table_one.csv``,
            ``summary.csv`` and ``figure_<run>.png`` (created if needed).
        quick: Shorter stages (:func:`demo_series`), for a fast look.
        seed: Run i is simulated with seed ``seed + i``; the calibration
            runs with ``1000 + seed``.
        progress: Called with each progress line and the printed tables
            (default :func:`print`, to stdout).

    Raises:
        OSError: ``out_dir`` cannot be created or written to (checked
            before anything is simulated).
    """
    started = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=out):  # fail now, not after the simulations
        pass
    results: list[StageResult] = []
    figures: list[Path] = []
    series = evaluate_series(ArmModel.from_urdf(), quick, seed, progress)
    for name, scenario, rec, estimates, run_results in series:
        results += run_results
        paper, online = estimates
        path = out / f"figure_{name}.png"
        batch = [
            (r.mean, r.reported_std) for r in run_results if r.estimator == "batch"
        ]
        if len(batch) != len(scenario.stages):
            batch = None
        figures.append(plot_run(path, name, scenario, rec, paper, online, batch))
    columns = [column for column, _ in RESULT_COLUMNS.values()]
    rows_one = table_one(results)
    files = [
        _write_csv(out / "results.csv", columns, result_rows(results)),
        _write_csv(out / "table_one.csv", TABLE_ONE_COLUMNS, rows_one),
        _write_csv(out / "summary.csv", SUMMARY_COLUMNS, summary(results)),
        *figures,
    ]
    progress(format_results(results))
    progress(format_table_one(rows_one))
    progress(format_targets(results))
    return DemoResult(results, files, rows_one, time.perf_counter() - started)
