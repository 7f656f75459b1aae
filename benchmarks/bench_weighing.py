"""The active weighing manoeuvre on series A (issue 13, section 1).

``python benchmarks/bench_weighing.py [--seeds 0,10,20]``: per pose of the
paper and seed, series A is simulated twice, held still and with the
manoeuvre (``series_a(weighing=True)``: :func:`estimator.plan_weighing`
one second into each stage), and each stage is weighed from one second in
by the paper's algorithm (the held run, as the paper did) and by the batch
fit with the demo's calibration, the centre of mass at the grasp point
(the paper's assumption) and left free. Targets, per stage: skyscale's
error ≤ ⅓ of the paper's and ≤ 1 % (≤ 2 % at 0.1 kg and below, 5 % at
36.3 g); printed against the error held still; then 273 g under series
B's oscillations, held and weighed. Then a 0.2 kg object 3 cm
off the grasp point along the tool's x axis (in the arm's plane), whose
centre of mass the fit should find within 5 mm. ``--armature`` gives the
estimators the servos' rotor inertia, as the plant has it (the demo's
estimators do without: held still it changes nothing).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from cosim import BaseOscillation, Scenario, Stage, paper_servos, series_a, simulate
from cosim.evaluation import fit_calibration, settled
from cosim.scenario import WEIGHING_DURATION, WEIGHING_START
from dynamics import ArmModel
from estimator import BatchEstimator, OnlineEstimator, PaperEstimator

POSES = ((0, 90), (45, 45), (90, 0))
SKIP = 1.0  # [s] into each stage, as the evaluation


def _limit(mass: float) -> float:
    """The issue's error bound at a payload [kg]."""
    if mass <= 0.0:
        return 0.005  # no load: 5 g, the paper's smallest step
    return mass * (0.05 if mass < 0.05 else 0.02 if mass <= 0.1 else 0.01)


def _settling(t, mass, truth, start, stop) -> float:
    """Seconds after ``start`` from which the online mass stays within 5 %
    of the truth (5 g at least) until ``stop`` [s] (inf: never)."""
    inside = (t >= start) & (t < stop)
    bad = inside & ~(np.abs(mass - truth) <= max(0.05 * truth, 0.005))
    if not bad.any():
        return 0.0
    last = t[bad].max()
    return float(last - start) if last < t[inside].max() else np.inf


def _paper(scenario, rec, run, k) -> float:
    """The paper's running average of 20 over a stage's settled samples [kg]
    (as ``cosim.evaluation``)."""
    return float(np.nanmean(run.averages[20][settled(scenario, rec, SKIP, k)]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,10,20")
    parser.add_argument(
        "--armature",
        action="store_true",
        help="give the estimators the servos' rotor inertia (the plant's)",
    )
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rotor = [s.rotor_inertia for s in paper_servos()] if args.armature else None
    arm = ArmModel.from_urdf(armature=rotor)
    calibration = fit_calibration(arm)
    met = total = 0
    settles = []
    for seed in seeds:
        for pose in POSES:
            held = series_a(pose)
            moved = series_a(pose, weighing=True)
            rec_held = simulate(held, arm, seed=seed)
            rec_moved = simulate(moved, arm, seed=seed)
            paper_run = PaperEstimator().run(rec_held)
            online = OnlineEstimator(arm, calibration, com=(0, 0, 0)).run(rec_moved)
            online_mass = np.array([e.mass for e in online])
            rows = []
            for k, stage in enumerate(moved.stages):
                truth = stage.payload_mass
                paper = _paper(held, rec_held, paper_run, k) - truth
                fits = []
                for rec, sc in ((rec_held, held), (rec_moved, moved)):
                    part = rec.select(settled(sc, rec, SKIP, k))
                    fit = BatchEstimator(arm, calibration, com=(0, 0, 0)).fit(part)
                    fits.append(fit.mass - truth)
                free = BatchEstimator(arm, calibration).fit(
                    rec_moved.select(settled(moved, rec_moved, SKIP, k))
                )
                bound = _limit(truth)
                ok = abs(fits[1]) <= min(abs(paper) / 3, bound) or (
                    truth == 0.0 and abs(fits[1]) <= bound
                )
                met += ok
                total += 1
                start = moved.starts[k] + WEIGHING_START + WEIGHING_DURATION
                stop = moved.starts[k] + stage.duration
                settle = _settling(rec_moved.t, online_mass, truth, start, stop)
                if truth > 0:
                    settles.append(settle)
                rows.append(
                    f"    {stage.name:>8}: paper {1000 * paper:+6.1f} g, held "
                    f"{1000 * fits[0]:+6.1f} g, weighed {1000 * fits[1]:+6.1f} g "
                    f"(c free {1000 * (free.mass - truth):+7.1f} g), "
                    f"{'met' if ok else 'missed'}; online settled {settle:.2f} s "
                    "after the manoeuvre"
                )
            print(f"seed {seed}, POS{pose}:")
            print("\n".join(rows))
    print(f"stages within ⅓ of the paper's error and the bound: {met}/{total}")
    settles = np.array(settles)
    print(
        f"online settled to 5 % (5 g at least) within 0.2 s of the manoeuvre's end: "
        f"{int((settles <= 0.2).sum())}/{len(settles)} loaded stages "
        f"(median {np.median(settles):.2f} s)"
    )
    # under series B's oscillation: the manoeuvre while the UAV shakes
    for direction in ("horizontal", "vertical"):
        shaken = Scenario(
            f"B {direction} weighed",
            tuple(
                Stage(
                    f"{f} Hz",
                    10.0,
                    (45, 45),
                    0.273,
                    base=BaseOscillation(direction, 0.05, f),
                    weighing=True,
                )
                for f in (0.5, 2.0)
            ),
        )
        still = Scenario(
            f"B {direction}",
            tuple(replace(st, weighing=False) for st in shaken.stages),
        )
        cells = []
        for scenario in (still, shaken):
            rec = simulate(scenario, arm, seed=seeds[0])
            for k, stage in enumerate(scenario.stages):
                part = rec.select(settled(scenario, rec, SKIP, k))
                fit = BatchEstimator(arm, calibration, com=(0, 0, 0)).fit(part)
                cells.append(f"{stage.name} {1000 * (fit.mass - 0.273):+.1f} g")
        print(
            f"series B {direction}, 273 g at POS(45, 45): held "
            f"{', '.join(cells[:2])}; weighed {', '.join(cells[2:])} "
            f"(bound ±{1000 * _limit(0.273):.1f} g)"
        )
    offset = Scenario(
        "3 cm off",
        (
            Stage("empty", 6.0, (45, 45), weighing=True),
            Stage("object", 6.0, (45, 45), 0.2, (0.03, 0.0, 0.0), weighing=True),
        ),
    )
    rec = simulate(offset, arm, seed=seeds[0])
    fit = BatchEstimator(arm, calibration).fit(
        rec.select(settled(offset, rec, SKIP, 1))
    )
    print(
        f"0.2 kg 3 cm off (x): mass {fit.mass:.4f} kg, centre of mass "
        f"x {1000 * fit.com[0]:+.1f} mm (truth +30.0), z {1000 * fit.com[2]:+.1f} mm "
        "(truth 0; target within 5 mm)"
    )


if __name__ == "__main__":
    main()
