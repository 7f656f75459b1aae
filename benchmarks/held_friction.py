"""The friction each simulated servo holds, stage by stage, against the model's.

    python benchmarks/held_friction.py

For the calibration runs (``cosim.evaluation.calibration_runs``: their poses,
masses and seeds) and the paper's series A (the demo's runs and seeds), per
stage's settled part and joint, it prints:

* ``ticks``: how many encoder values the joint showed (1: stuck; 2 or more:
  hunting across a tick edge, or creeping);
* ``d``: the mean friction side the estimators use
  (:func:`estimator.segments.friction_side`: −1 sagged into the pose, 0 no
  motion seen);
* ``held``: what friction put in the reading [mN·m]: the reading through the
  servo's exact calibration, less back-EMF, less the true joint torque;
* ``left``: what the estimators' measurement keeps of it [mN·m]: the reading
  through the fitted calibration (``fit_calibration``, as in the demo), less
  its direction term ``d · coulomb`` and back-EMF, less the true torque.

``left`` is what biases that stage's estimate, joint by joint; at
POS(0, 90) 1 mN·m is about 1 g of payload. This is the measurement behind
the README's "what limits the accuracy" and issue 4's closing notes.
"""

from __future__ import annotations

import numpy as np

from cosim import paper_series, paper_servos, simulate
from cosim.evaluation import calibration_runs, fit_calibration, settled
from dynamics import ArmModel
from estimator.payload_model import calibration_list, regression_data


def stage_rows(arm, rec, exact, fitted):
    """(mass [kg], ticks, d, held [N·m], left [N·m]) per stage of ``rec``."""
    data = regression_data(arm, rec)
    truth = np.asarray(rec.truth["tau"])
    held, left = data.calibrated(exact) - truth, data.calibrated(fitted) - truth
    stages = np.asarray(rec.truth["stage"])
    rows = []
    for k in np.unique(stages):
        sel = stages == k
        ticks = [len(np.unique(rec.q[sel, j])) for j in range(arm.nq)]
        side = data.friction_side[sel].mean(axis=0)
        mass = rec.truth["mass"][sel][0]
        rows.append((mass, ticks, side, held[sel].mean(axis=0), left[sel].mean(axis=0)))
    return rows


def main() -> None:
    arm = ArmModel.from_urdf()
    servos = paper_servos()
    exact = [s.exact_calibration() for s in servos]
    calibration = calibration_runs(arm, servos)
    fitted = calibration_list(arm, fit_calibration(arm, servos, runs=calibration))
    print(
        f"{'run':14s} {'load':>5s}  {'ticks':>5s}  {'d':>10s}  "
        f"{'held [mN·m]':>13s}  {'left [mN·m]':>13s}"
    )
    runs = [(f"cal {i}", r) for i, r in enumerate(calibration)]
    for i, (name, scenario) in enumerate(paper_series().items()):
        if name.startswith("A"):
            rec = simulate(scenario, arm, seed=i)
            runs.append((name, rec.select(settled(scenario, rec, 2.0))))
    for name, rec in runs:
        for mass, ticks, side, held, left in stage_rows(arm, rec, exact, fitted):
            print(
                f"{name:14s} {mass * 1e3:4.0f}g  {ticks[0]:2d} {ticks[1]:2d}  "
                f"{side[0]:+4.1f} {side[1]:+4.1f}  {held[0] * 1e3:+6.1f} "
                f"{held[1] * 1e3:+6.1f}  {left[0] * 1e3:+6.1f} {left[1] * 1e3:+6.1f}"
            )


if __name__ == "__main__":
    main()
