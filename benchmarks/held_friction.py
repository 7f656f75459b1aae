"""The friction each simulated servo holds, stage by stage, against the model's.

    python benchmarks/held_friction.py

For the calibration runs (``cosim.evaluation.calibration_runs``: their poses,
masses and seeds) and the paper's series A (the demo's runs and seeds), per
stage's settled part and joint, it prints:

* ``ticks``: how many encoder values the joint showed (1: stuck; 2 or more:
  hunting across a tick edge, or creeping);
* ``upper``: the fraction of samples at the highest of them (1 when stuck);
* ``d``: the mean friction side the estimators use
  (:func:`estimator.segments.friction_side`: −1 sagged into the pose, 0 no
  motion seen);
* ``held``: what friction put in the reading [mN·m]: the reading through the
  servo's exact calibration, less back-EMF, less the true joint torque;
* ``left``: what the estimators' measurement keeps of it [mN·m]: the reading
  through the fitted calibration (``fit_calibration``, as in the demo), less
  its direction term ``d · coulomb`` and back-EMF, less the true torque.

``left`` is what biases that stage's estimate, joint by joint; at
POS(0, 90) 1 mN·m is about 1 g of payload.

Then the staircase (:func:`staircase`): single grasps of payloads from 100
to 380 g in 5 g steps at POS(0, 90), each a run of its own, grouped where
both servos end at the same encoder ticks with the same readings bit for
bit. Loads within a group are the same to every estimator that sees the
arm held still. This is the measurement behind the README's "what limits
the accuracy" and issue 4's closing notes.
"""

from __future__ import annotations

import numpy as np

from cosim import paper_series, paper_servos, series_a, simulate
from cosim.evaluation import calibration_runs, fit_calibration, settled
from dynamics import ArmModel
from estimator.payload_model import calibration_list, regression_data


def stage_rows(arm, rec, exact, fitted):
    """(mass [kg], ticks, upper, d, held [N·m], left [N·m]) per stage of ``rec``."""
    data = regression_data(arm, rec)
    truth = np.asarray(rec.truth["tau"])
    held, left = data.calibrated(exact) - truth, data.calibrated(fitted) - truth
    stages = np.asarray(rec.truth["stage"])
    rows = []
    for k in np.unique(stages):
        sel = stages == k
        ticks = [len(np.unique(rec.q[sel, j])) for j in range(arm.nq)]
        upper = np.mean(rec.q[sel] == rec.q[sel].max(axis=0), axis=0)
        side = data.friction_side[sel].mean(axis=0)
        mass = rec.truth["mass"][sel][0]
        rows.append(
            (mass, ticks, upper, side, held[sel].mean(axis=0), left[sel].mean(axis=0))
        )
    return rows


def staircase(arm, pose=(0, 90), masses=None, seed: int = 0) -> list[list[float]]:
    """Payloads [kg] that the held servos read the same, in groups.

    ``pose``: joint angles [°]; ``masses``: ascending [kg], default 100 to
    380 g in 5 g steps. Each mass is grasped once (``series_a(pose, (m,))``,
    4 s stages, seed ``seed``); the settled part's encoder ticks and Present
    Load registers (raw, sample by sample) are compared: consecutive masses
    whose readings are equal bit for bit form a group.
    """
    masses = np.arange(100, 381, 5) / 1000 if masses is None else masses
    groups, last = [], None
    for m in masses:
        scenario = series_a(pose, (float(m),), stage_duration=4.0)
        rec = simulate(scenario, arm, seed=seed)
        part = rec.select(settled(scenario, rec, 2.0, 1))
        raw = part.raw
        key = (raw["position_ticks"].tobytes(), raw["load_register"].tobytes())
        if key == last:
            groups[-1].append(float(m))
        else:
            groups.append([float(m)])
        last = key
    return groups


def main() -> None:
    arm = ArmModel.from_urdf()
    servos = paper_servos()
    exact = [s.exact_calibration() for s in servos]
    calibration = calibration_runs(arm, servos)
    fitted = calibration_list(arm, fit_calibration(arm, servos, runs=calibration))
    print(
        f"{'run':14s} {'load':>5s}  {'ticks':>5s}  {'upper':>9s}  {'d':>10s}  "
        f"{'held [mN·m]':>13s}  {'left [mN·m]':>13s}"
    )
    runs = [(f"cal {i}", r) for i, r in enumerate(calibration)]
    for i, (name, scenario) in enumerate(paper_series().items()):
        if name.startswith("A"):
            rec = simulate(scenario, arm, seed=i)
            runs.append((name, rec.select(settled(scenario, rec, 2.0))))
    for name, rec in runs:
        for mass, ticks, upper, side, held, left in stage_rows(arm, rec, exact, fitted):
            print(
                f"{name:14s} {mass * 1e3:4.0f}g  {ticks[0]:2d} {ticks[1]:2d}  "
                f"{upper[0]:4.2f} {upper[1]:4.2f}  "
                f"{side[0]:+4.1f} {side[1]:+4.1f}  {held[0] * 1e3:+6.1f} "
                f"{held[1] * 1e3:+6.1f}  {left[0] * 1e3:+6.1f} {left[1] * 1e3:+6.1f}"
            )

    print("payloads read the same held still at POS(0, 90) (one grasp each) [g]:")
    for group in staircase(arm):
        if len(group) > 1:
            print(f"  {group[0] * 1e3:.0f}–{group[-1] * 1e3:.0f}")


if __name__ == "__main__":
    main()
