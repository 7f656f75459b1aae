"""The accuracy targets over several seeds, against what friction leaves.

    python benchmarks/accuracy_seeds.py [--seeds 0 10 20] [--quick]

Runs what ``skyscale demo --seed S`` evaluates (the calibration fitted on
runs seeded 1000 + S, run i of the paper's series seeded S + i; no figures)
for every seed given, and counts per seed, over the 20 stages:

* ``⅓ paper``: issue 4's target, |error| ≤ ⅓ of the paper algorithm's on
  the same data;
* ``2σ``: |error| ≤ twice the std the estimator reports (is its
  uncertainty honest?);
* ``floor``: |error| ≤ the larger of that third and the error of a batch
  fit given the servos' exact calibration (``bench_cosim.friction_floor``:
  what the servos' held friction alone leaves on that stage);
* settling: load changes after which the online estimate stays within 5 %
  (at least 5 g) from 0.2 s on.

Then every stage that misses the target on some seed: its allowance, the
exact-calibration error, and the batch and online errors per seed [g].
About 15 s per seed on the 2-core machine; ``--quick`` shortens the stages
as ``skyscale demo --quick`` does (the figures in issue 4's notes are not
quick).
"""

from __future__ import annotations

import argparse
import math

from bench_cosim import friction_floor

from cosim.demo import evaluate_series, summary, target_counts
from dynamics import ArmModel


def seed_rows(arm, seed: int, quick: bool) -> tuple[list[dict], dict[str, float]]:
    """What ``skyscale demo --seed seed`` evaluates: summary rows and counts.

    The rows are :func:`cosim.demo.summary`'s, each with ``floor_kg`` (the
    exact-calibration batch error) and ``batch_std_kg``, ``online_std_kg``
    (the stds the estimators report) added; the counts are
    :func:`cosim.demo.target_counts`' and ``batch_floor``, ``online_floor``:
    the stages whose error is at most the larger of ⅓ of the paper's and
    that floor.
    """
    rows, results = [], []
    quiet = lambda _: None  # noqa: E731
    for _, scenario, rec, _, run_results in evaluate_series(arm, quick, seed, quiet):
        floor = dict(friction_floor(arm, scenario, rec))
        reported = {(r.stage, r.estimator): r.reported_std for r in run_results}
        for row in summary(run_results):
            row["floor_kg"] = floor[row["stage"]]
            for est in ("batch", "online"):
                row[f"{est}_std_kg"] = reported[(row["stage"], est)]
            rows.append(row)
        results += run_results
    counts = target_counts(results)
    for est in ("batch", "online"):
        counts[f"{est}_floor"] = sum(
            abs(r[f"{est}_error_kg"])
            <= max(abs(r["paper_error_kg"]) / 3, abs(r["floor_kg"]))
            for r in rows
        )
    return rows, counts


#: The counts printed per seed, and their column heads.
COLUMNS = {
    "batch": "batch ⅓",
    "online": "online ⅓",
    "batch_2σ": "batch 2σ",
    "online_2σ": "online 2σ",
    "batch_floor": "batch floor",
    "online_floor": "online floor",
    "settled": "settled",
    "changes": "changes",
}


def misses(by_seed: dict[int, list[dict]]) -> list[str]:
    """Lines for each stage that misses ⅓ of the paper's error on some seed [g]."""
    lines = []
    keys = [(r["run"], r["stage"]) for r in next(iter(by_seed.values()))]
    for run, stage in keys:
        cells, missed = [], False
        for seed, rows in by_seed.items():
            r = next(x for x in rows if (x["run"], x["stage"]) == (run, stage))
            # as the target counts it (NaN: missed)
            met = [r[f"{est}_over_paper"] <= 1 / 3 for est in ("batch", "online")]
            missed |= not all(met)
            b, o = r["batch_error_kg"], r["online_error_kg"]
            cells.append(
                f"s{seed}: ⅓ {abs(r['paper_error_kg']) / 3 * 1e3:4.1f} "
                f"floor {r['floor_kg'] * 1e3:+5.1f} "
                f"batch {b * 1e3:+5.1f} online {o * 1e3:+5.1f}"
            )
        if missed:
            lines.append(f"{run:<13}{stage:<9}" + " | ".join(cells))
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 10, 20])
    parser.add_argument("--quick", action="store_true", help="shorter stages")
    args = parser.parse_args()
    arm = ArmModel.from_urdf()
    evaluated = {seed: seed_rows(arm, seed, args.quick) for seed in args.seeds}
    by_seed = {seed: rows for seed, (rows, _) in evaluated.items()}
    print(f"{'seed':<6}" + "".join(f"{head:>14}" for head in COLUMNS.values()))
    for seed, (_, c) in evaluated.items():
        print(f"{seed:<6}" + "".join(f"{c[key]:>14d}" for key in COLUMNS))
    n = len(next(iter(by_seed.values())))
    print(f"(of {n} stages; settled of the load changes)")
    print("stages missing ⅓ of the paper's error on some seed [g]:")
    print("\n".join(misses(by_seed)) or "  none")
    for est in ("batch", "online"):
        ratios = [
            (abs(r[f"{est}_error_kg"]) / r[f"{est}_std_kg"], seed, r["run"], r["stage"])
            for seed, rows in by_seed.items()
            for r in rows
            if r[f"{est}_std_kg"] > 0  # not NaN (a stage gated throughout), not 0
        ]
        finite = [x for x in ratios if math.isfinite(x[0])]
        ratio, seed, run, stage = max(finite, default=(math.nan, "-", "-", "-"))
        where = f"{run} {stage}, seed {seed}"
        print(f"{est}: largest |error| / reported σ {ratio:.2f} ({where})")


if __name__ == "__main__":
    main()
