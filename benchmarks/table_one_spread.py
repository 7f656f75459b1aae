"""Seed-to-seed spread of the quick demo's Table I, for the test's tolerances.

    python benchmarks/table_one_spread.py [--seeds 30]

Simulates the quick demo's run A0-90 for seeds 0 … N−1 and runs the paper's
algorithm on each. Per Table I row (0, 138, 273, 360 g) it prints the mean m
over the seeds of the running average of 20 (over each stage's settled
part), its sample std s, |paper − m| and the tolerance |paper − m| + 4 s
[g] that ``tests/test_demo.py`` rounds up to the gram.
"""

from __future__ import annotations

import argparse

import numpy as np

from cosim import simulate
from cosim.demo import PAPER_TABLE_ONE, demo_series
from cosim.evaluation import settled
from dynamics import ArmModel
from estimator import PaperEstimator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="simulated seeds")
    args = parser.parse_args()
    arm = ArmModel.from_urdf()
    scenario = demo_series(quick=True)["A0-90"]
    values = []
    for seed in range(args.seeds):
        rec = simulate(scenario, arm, seed=seed)
        averages = PaperEstimator().run(rec).averages[20]
        stages = range(len(scenario.stages))
        values.append(
            [np.nanmean(averages[settled(scenario, rec, 2.0, k)]) for k in stages]
        )
    grams = np.array(values) * 1e3
    mean, std = grams.mean(axis=0), grams.std(axis=0, ddof=1)
    paper = np.array([row[1] for row in PAPER_TABLE_ONE]) * 1e3
    print("object [g]   mean m    std s  |paper − m|  tolerance [g]")
    for obj, m, s, p in zip(PAPER_TABLE_ONE, mean, std, paper, strict=True):
        print(
            f"{obj[0] * 1e3:10.0f} {m:8.1f} {s:8.2f} {abs(p - m):12.1f} "
            f"{abs(p - m) + 4 * s:14.1f}"
        )


if __name__ == "__main__":
    main()
