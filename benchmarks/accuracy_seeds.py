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

from cosim import paper_servos
from cosim.demo import (
    SETTLING_TARGET,
    demo_series,
    evaluate_series,
    load_changes,
    summary,
)
from cosim.evaluation import fit_calibration
from dynamics import ArmModel


def seed_rows(arm, seed: int, quick: bool) -> list[dict]:
    """One row per stage of every run: the demo's summary, σs and the floor.

    Adds to :func:`cosim.demo.summary`'s columns ``batch_std_kg``,
    ``online_std_kg`` (the estimators' reported stds) and ``floor_kg`` (the
    exact-calibration batch error).
    """
    servos = paper_servos()
    calibration = fit_calibration(arm, servos, seed=1000 + seed)
    runs = demo_series(quick)
    rows = []
    series = evaluate_series(arm, servos, calibration, runs, seed, lambda _: None)
    for _, scenario, rec, _, results in series:
        floor = dict(friction_floor(arm, scenario, rec))
        reported = {(r.stage, r.estimator): r.reported_std for r in results}
        for row in summary(results):
            row["batch_std_kg"] = reported[(row["stage"], "batch")]
            row["online_std_kg"] = reported[(row["stage"], "online")]
            row["floor_kg"] = floor[row["stage"]]
            rows.append(row)
    return rows


def counts(rows: list[dict]) -> dict[str, int]:
    """How many stages (and load changes) meet each criterion."""
    names = ("batch ⅓", "online ⅓", "batch 2σ", "online 2σ", "batch floor")
    out = dict.fromkeys((*names, "online floor", "settled", "changes"), 0)
    for r in rows:
        allowance = abs(r["paper_error_kg"]) / 3
        floor = max(allowance, abs(r["floor_kg"]))
        for est in ("batch", "online"):
            error = abs(r[f"{est}_error_kg"])
            out[f"{est} ⅓"] += error <= allowance
            out[f"{est} 2σ"] += error <= 2 * r[f"{est}_std_kg"]
            out[f"{est} floor"] += error <= floor
    for r in load_changes(rows):
        out["changes"] += 1
        out["settled"] += r["online_settling_s"] <= SETTLING_TARGET  # NaN: not
    return out


def misses(by_seed: dict[int, list[dict]]) -> list[str]:
    """Lines for each stage that misses ⅓ of the paper's error on some seed [g]."""
    lines = []
    keys = [(r["run"], r["stage"]) for r in next(iter(by_seed.values()))]
    for run, stage in keys:
        cells, missed = [], False
        for seed, rows in by_seed.items():
            r = next(x for x in rows if (x["run"], x["stage"]) == (run, stage))
            allowance = abs(r["paper_error_kg"]) / 3
            b, o = r["batch_error_kg"], r["online_error_kg"]
            missed |= not (abs(b) <= allowance and abs(o) <= allowance)  # NaN: missed
            cells.append(
                f"s{seed}: ⅓ {allowance * 1e3:4.1f} floor {r['floor_kg'] * 1e3:+5.1f} "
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
    by_seed = {seed: seed_rows(arm, seed, args.quick) for seed in args.seeds}
    table = {seed: counts(rows) for seed, rows in by_seed.items()}
    names = list(next(iter(table.values())))
    print(f"{'seed':<6}" + "".join(f"{n:>14}" for n in names))
    for seed, c in table.items():
        print(f"{seed:<6}" + "".join(f"{c[n]:>14d}" for n in names))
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
