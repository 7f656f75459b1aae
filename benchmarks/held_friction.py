"""The friction each simulated servo holds, stage by stage, against the model's.

    python benchmarks/held_friction.py

For the calibration runs (``cosim.evaluation.calibration_runs``: their poses,
masses and seeds), the paper's series A (the demo's runs and seeds) and six
other poses (:data:`OTHER_POSES`), per stage's settled part and joint, it
prints:

* ``ticks``: how many encoder values the joint showed (1: stuck; 2 or more:
  hunting across a tick edge, or creeping);
* ``high``: where the joint shows exactly two encoder values, the fraction of
  samples at the one where its reading is the larger torque (where its
  controller pushes harder); blank otherwise;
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

Then a lead (:func:`dither_lead`): over the loaded stages where the AX-18A
hunts between two ticks, how the MX-28's held friction follows the AX-18A's
``high`` fraction, and how well a line fitted on the calibration runs'
stages alone predicts the other stages, against the calibration runs' mean.

Then the staircase (:func:`staircase`): single grasps of payloads from 100
to 380 g in 5 g steps at POS(0, 90), each a run of its own, grouped where
both servos end at the same encoder ticks with the same readings bit for
bit. Loads within a group are the same to every estimator that sees the
arm held still. This is the measurement behind docs/paper_experiments.md's "what limits
the accuracy" and issue 4's closing notes.
"""

from __future__ import annotations

import numpy as np

from cosim import paper_series, paper_servos, series_a, simulate
from cosim.evaluation import calibration_runs, fit_calibration, settled
from dynamics import ArmModel
from estimator.payload_model import calibration_list, regression_data


def stage_rows(arm, rec, exact, fitted):
    """(mass [kg], ticks, high, d, held [N·m], left [N·m]) per stage of ``rec``."""
    data = regression_data(arm, rec)
    truth = np.asarray(rec.truth["tau"])
    reading = data.calibrated(exact)
    held, left = reading - truth, data.calibrated(fitted) - truth
    stages = np.asarray(rec.truth["stage"])
    rows = []
    for k in np.unique(stages):
        sel = stages == k
        ticks = [len(np.unique(rec.q[sel, j])) for j in range(arm.nq)]
        high = np.array(
            [_high_fraction(rec.q[sel, j], reading[sel, j]) for j in range(arm.nq)]
        )
        side = data.friction_side[sel].mean(axis=0)
        mass = rec.truth["mass"][sel][0]
        rows.append(
            (mass, ticks, high, side, held[sel].mean(axis=0), left[sel].mean(axis=0))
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


#: Poses [°] and masses [kg] beyond the calibration runs' and the paper's,
#: for the lead (seeds 500 + i).
OTHER_POSES = ((10, 80), (40, 50), (50, 20), (80, 10), (25, 40), (65, 60))
OTHER_MASSES = (0.12, 0.24, 0.33)


def _high_fraction(q: np.ndarray, torque: np.ndarray) -> float:
    """Share of samples at the higher-torque one of exactly two ticks, or NaN."""
    ticks = np.unique(q)
    if ticks.size != 2:
        return float("nan")
    at_upper = q == ticks[1]
    upper_higher = torque[at_upper].mean() > torque[~at_upper].mean()
    return float(np.mean(at_upper if upper_higher else ~at_upper))


def _cell(value: float) -> str:
    return "    " if np.isnan(value) else f"{value:4.2f}"


def dither_lead(rows) -> str:
    """The MX-28's held friction against the AX-18A's ``high`` fraction.

    ``rows``: (from the calibration runs?, mass [kg], high (nq,), held (nq,)
    [N·m]) per stage; the loaded stages where the AX-18A (joint 2) shows two
    ticks are used.
    Returns lines: the correlation over them, the line ``held ≈ a + b·high``
    fitted on the calibration runs' stages, and its rms on the others [mN·m]
    beside that of the calibration runs' mean (what a constant direction
    term predicts).
    """
    used = [
        (is_cal, high[1], held[0] * 1e3)
        for is_cal, mass, high, held in rows
        if mass > 0 and not np.isnan(high[1])
    ]
    cal, high, held = (np.array([u[i] for u in used]) for i in range(3))
    line = np.polyfit(high[cal], held[cal], 1)
    other = ~cal
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    by_line = rms(held[other] - np.polyval(line, high[other]))
    by_mean = rms(held[other] - held[cal].mean())
    return "\n".join(
        [
            f"MX-28 held friction against the AX-18A's high fraction, {len(used)} "
            f"stages: correlation {np.corrcoef(high, held)[0, 1]:+.2f}",
            f"  fitted on the {int(cal.sum())} calibration stages: held ≈ "
            f"{line[1]:+.1f} {line[0]:+.1f}·high mN·m; on the {int(other.sum())} "
            f"others rms {by_line:.1f} mN·m (the calibration stages' mean: "
            f"{by_mean:.1f})",
        ]
    )


def main() -> None:
    arm = ArmModel.from_urdf()
    servos = paper_servos()
    exact = [s.exact_calibration() for s in servos]
    cal_runs = calibration_runs(arm, servos)
    fitted = calibration_list(arm, fit_calibration(arm, servos, runs=cal_runs))
    print(
        f"{'run':14s} {'load':>5s}  {'ticks':>5s}  {'high':>9s}  {'d':>10s}  "
        f"{'held [mN·m]':>13s}  {'left [mN·m]':>13s}"
    )
    runs = [(f"cal {i}", r) for i, r in enumerate(cal_runs)]
    for i, (name, scenario) in enumerate(paper_series().items()):
        if name.startswith("A"):
            rec = simulate(scenario, arm, seed=i)
            runs.append((name, rec.select(settled(scenario, rec, 2.0))))
    for i, pose in enumerate(OTHER_POSES):
        scenario = series_a(pose, OTHER_MASSES, stage_duration=6.0)
        rec = simulate(scenario, arm, servos, seed=500 + i)
        runs.append((f"{pose}", rec.select(settled(scenario, rec, 2.0))))
    rows = []
    for name, rec in runs:
        for mass, ticks, high, side, held, left in stage_rows(arm, rec, exact, fitted):
            rows.append((name.startswith("cal "), mass, high, held))
            print(
                f"{name:14s} {mass * 1e3:4.0f}g  {ticks[0]:2d} {ticks[1]:2d}  "
                f"{_cell(high[0])} {_cell(high[1])}  "
                f"{side[0]:+4.1f} {side[1]:+4.1f}  {held[0] * 1e3:+6.1f} "
                f"{held[1] * 1e3:+6.1f}  {left[0] * 1e3:+6.1f} {left[1] * 1e3:+6.1f}"
            )

    print(dither_lead(rows))
    print("payloads read the same held still at POS(0, 90) (one grasp each) [g]:")
    for group in staircase(arm):
        if len(group) > 1:
            print(f"  {group[0] * 1e3:.0f}–{group[-1] * 1e3:.0f}")


if __name__ == "__main__":
    main()
