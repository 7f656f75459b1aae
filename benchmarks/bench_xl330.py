"""The XL330 pendulum bench (issue 12's first target): mass on held-out logs.

``python benchmarks/bench_xl330.py [--data DIR]`` reads the BAM authors'
16 XL330 logs (default ``../shared/data/bam-xl330``; two of them ship in
``tests/data/bam-xl330``, Apache-2.0) with :func:`estimator.read_log`, on
``tests/data/pendulum.urdf`` with the BAM armature (0.0018 kg·m², their
identified model M1), and weighs the known 0.49 kg at 0.10 m the way a user
would: ``calibrate(moving=True, friction=...)`` on the calibration logs
(``sin_sin`` and ``up_and_down``) with the known load, then
``BatchEstimator(com=(0, 0, 0))`` and ``OnlineEstimator(com=(0, 0, 0))`` on
the others (``lift_and_drop``, ``sin_time_square``). Three ways:

* every P gain calibrated together, for each friction family (BAM's
  M1–M4: ``coulomb``, ``stribeck``, ``load``: the friction growing with
  the gears' torque, ``stribeck-load``);
* calibrated per P gain (the servo settings of the log weighed);
* the online estimator against the batch fit on every log, with the change
  events it raised (the load is constant throughout).

Last, what no friction model can take out: per log, the torque the known
load needs against the torque the reading gives through the DC motor model
(kt, R of BAM M1), fitted as one factor on the sliding samples with Coulomb
and viscous terms free. Targets: |error| ≤ 3 % with |error| ≤ 2σ; the online
estimate within 2 % of the batch fit, no change event.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from dynamics import ArmModel, Payload
from estimator import (
    FRICTION_FAMILIES,
    BatchEstimator,
    OnlineEstimator,
    calibrate,
    read_log,
)
from estimator.segments import REST_SPEED

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = {
    "t": "timestamp",
    "q": "position",
    "v": "speed",
    "pwm": "load",
    "voltage": "input_volts",
}
ARMATURE = 0.0018141672784458866  # [kg·m²], bam-params/xl330/m1.json
MASS = 0.49  # [kg] at 0.10 m
CALIBRATION = ("sin_sin", "up_and_down")


def _runs(files):
    runs = []
    for path in files:
        meta = json.loads(path.read_text())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the bench's 7.3 V is above the rating
            rec = read_log(path, ["XL330"], COLUMNS, cutoff=8.0)
        enabled = np.array([e["torque_enable"] for e in meta["entries"]], dtype=bool)
        runs.append((meta, rec.select(enabled)))
    return runs


def _weigh(arm, runs, friction: str, same_gain: bool) -> None:
    errors, covered, beyond = [], 0, 0
    gains = sorted({m["kp"] for m, _ in runs}) if same_gain else [None]
    for kp in gains:
        train = [
            r
            for m, r in runs
            if m["trajectory"] in CALIBRATION and kp in (None, m["kp"])
        ]
        result = calibrate(
            arm, train, [MASS] * len(train), moving=True, friction=friction
        )
        cal = result.calibrations["joint1"]
        if kp is None or kp == gains[0]:
            print(
                f"  calibration ({'P gain ' + str(kp) if kp else 'all P gains'}): "
                f"gain {cal.gain:.3f} ± {100 * cal.gain_std:.0f} %, Coulomb "
                f"{cal.coulomb:.4f} N·m, viscous {cal.damping:.4f} N·m·s/rad, "
                f"load {cal.load_friction:.3f}, band ±{cal.friction:.3f} N·m, "
                f"noise {result.noise_std[0]:.3f} N·m"
            )
        for meta, rec in runs:
            if meta["trajectory"] in CALIBRATION or kp not in (None, meta["kp"]):
                continue
            fit = BatchEstimator(arm, result, com=(0.0, 0.0, 0.0)).fit(rec)
            err, sigmas = (fit.mass - MASS) / MASS, abs(fit.mass - MASS) / fit.mass_std
            errors.append(abs(err))
            covered += sigmas <= 2
            beyond += fit.valid and sigmas > 3
            print(
                f"    {meta['trajectory']:<16} kp {meta['kp']:>3}: {fit.mass:.3f} ± "
                f"{fit.mass_std:.3f} kg ({100 * err:+5.1f} %, {sigmas:4.1f} σ), "
                f"valid {fit.valid}"
            )
    print(
        f"    mean |error| {100 * np.mean(errors):.1f} % (target ≤ 3 %); |error| ≤ 2σ "
        f"on {covered}/{len(errors)}; valid beyond 3σ: {beyond}"
    )


def _online(arm, runs) -> None:
    train = [r for m, r in runs if m["trajectory"] in CALIBRATION]
    result = calibrate(arm, train, [MASS] * len(train), moving=True, friction="load")
    within, events = 0, 0
    for meta, rec in runs:
        batch = BatchEstimator(arm, result, com=(0.0, 0.0, 0.0)).fit(rec)
        online = OnlineEstimator(arm, result, com=(0.0, 0.0, 0.0)).run(rec)
        changes = sum("change" in e.events for e in online)
        gap = (online[-1].mass - batch.mass) / batch.mass
        within += abs(gap) <= 0.02
        events += changes
        print(
            f"    {meta['trajectory']:<16} kp {meta['kp']:>3}: batch {batch.mass:.3f}"
            f" kg, online {online[-1].mass:.3f} kg ({100 * gap:+5.1f} %), "
            f"{changes} change events"
        )
    print(
        f"    online within 2 % of batch on {within}/{len(runs)} logs; "
        f"change events: {events} (target 0)"
    )


def _torque_factor(arm, runs) -> None:
    """Per log: the needed torque over the reading's, one factor [-]."""
    for meta, rec in runs:
        needed = np.array(
            [
                arm.joint_torques(q, v, a, payload=Payload(MASS))[0]
                for q, v, a in zip(rec.q, rec.v, rec.a, strict=True)
            ]
        )
        moving = np.abs(rec.v[:, 0]) > REST_SPEED
        v = rec.v[moving, 0]
        design = np.column_stack([rec.tau[moving, 0], -np.sign(v), -v])
        (factor, *_), *_ = np.linalg.lstsq(design, needed[moving], rcond=None)
        print(f"    {meta['trajectory']:<16} kp {meta['kp']:>3}: {factor:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=ROOT.parent / "shared" / "data" / "bam-xl330"
    )
    args = parser.parse_args()
    files = sorted(args.data.glob("*.json"))
    if not files:
        raise SystemExit(f"{args.data}: no logs")
    arm = ArmModel.from_urdf(
        ROOT / "tests" / "data" / "pendulum.urdf", "mount", "tip", armature=[ARMATURE]
    )
    runs = _runs(files)
    for friction in FRICTION_FAMILIES:
        print(f"friction={friction!r}, every P gain calibrated together:")
        _weigh(arm, runs, friction, same_gain=False)
    print("friction='load', calibrated at the P gain of the log weighed:")
    _weigh(arm, runs, "load", same_gain=True)
    print("online (friction='load', centre of mass known) against the batch fit:")
    _online(arm, runs)
    print("needed torque / reading's torque per log (one factor; kt, R of BAM M1):")
    _torque_factor(arm, runs)


if __name__ == "__main__":
    main()
