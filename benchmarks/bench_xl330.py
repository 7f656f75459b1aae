"""The XL330 pendulum bench (issue 12's first target): mass on held-out logs.

``python benchmarks/bench_xl330.py [--data DIR]`` reads the BAM authors'
16 XL330 logs (default ``../shared/data/bam-xl330``; two of them ship in
``tests/data/bam-xl330``, Apache-2.0) with :func:`estimator.read_log`, on
``tests/data/pendulum.urdf`` with the BAM armature (0.0018 kg·m², their
identified model m1), fits a friction model on the moving samples
(|ω| > 0.05 rad/s) of the calibration logs (``sin_sin`` and ``up_and_down``,
every P gain) with the known 0.49 kg, and weighs the others (``lift_and_drop``,
``sin_time_square``) by least squares on the calibrated torques. Two models:

* Coulomb–viscous (BAM m1's family): τ = g·r + o − c·sign(ω) − b·ω;
* plus load-dependent friction (m3's family): the Coulomb term grows with
  the gearbox torque, c + c_L |τ|.

Both are fitted as the readings regressed on the model's torque (the model's
torque is exact given the known load; the readings carry the noise: the other
way round the noise would shrink the gain). Target: |error| ≤ 3 % with a σ
that covers it. Prints each log's mass and error, and the mean |error|.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from dynamics import ArmModel, Payload
from estimator import read_log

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
MOVING = 0.05  # [rad/s]
CALIBRATION = ("sin_sin", "up_and_down")


def _log(path: Path, arm: ArmModel):
    meta = json.loads(path.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bench's 7.3 V is above the rating
        rec = read_log(path, ["XL330"], COLUMNS, cutoff=8.0)
    enabled = np.array([e["torque_enable"] for e in meta["entries"]], dtype=bool)
    rec = rec.select(enabled)
    arm_alone = np.array(
        [
            arm.joint_torques(q, v, a)[0]
            for q, v, a in zip(rec.q, rec.v, rec.a, strict=True)
        ]
    )
    per_kg = (
        np.array(
            [
                arm.joint_torques(q, v, a, payload=Payload(1.0))[0]
                for q, v, a in zip(rec.q, rec.v, rec.a, strict=True)
            ]
        )
        - arm_alone
    )
    moving = np.abs(rec.v[:, 0]) > MOVING
    return meta, rec.tau[moving, 0], rec.v[moving, 0], arm_alone[moving], per_kg[moving]


def _fit(logs, load_dependent: bool):
    reading = np.concatenate([x[1] for x in logs])
    speed = np.concatenate([x[2] for x in logs])
    model = np.concatenate([x[3] + MASS * x[4] for x in logs])
    side = np.sign(speed)
    columns = [model, np.ones_like(model), side, speed]
    if load_dependent:
        columns.append(side * np.abs(model))
    coef, *_ = np.linalg.lstsq(np.column_stack(columns), reading, rcond=None)
    gain = 1.0 / coef[0]
    offset, coulomb, viscous = -coef[1] * gain, coef[2] * gain, coef[3] * gain
    load = coef[4] * gain if load_dependent else 0.0
    return gain, offset, coulomb, viscous, load


def _weigh(log, cal):
    _, reading, speed, arm_alone, per_kg = log
    gain, offset, coulomb, viscous, load = cal
    side = np.sign(speed)
    y = gain * reading + offset - side * coulomb - viscous * speed
    tau = y / (1.0 + side * load * np.sign(y))  # the load-dependent term inverted
    target = tau - arm_alone
    mass = per_kg @ target / (per_kg @ per_kg)
    residual = target - mass * per_kg
    std = np.std(residual) / np.sqrt(per_kg @ per_kg)  # white-noise σ (optimistic)
    return mass, std


def _product(files, arm) -> None:
    """skyscale's own path: calibrate(moving=True), then the batch fit."""
    from estimator import BatchEstimator, calibrate

    runs = []
    for path in files:
        meta = json.loads(path.read_text())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = read_log(path, ["XL330"], COLUMNS, cutoff=8.0)
        enabled = np.array([e["torque_enable"] for e in meta["entries"]], dtype=bool)
        runs.append((meta, rec.select(enabled)))
    train = [r for m, r in runs if m["trajectory"] in CALIBRATION]
    result = calibrate(arm, train, [MASS] * len(train), moving=True)
    cal = result.calibrations["joint1"]
    print(
        f"skyscale (calibrate(moving=True), BatchEstimator): gain {cal.gain:.3f}, "
        f"Coulomb {cal.coulomb:.4f} N·m, viscous {cal.damping:.4f} N·m·s/rad, "
        f"band ±{cal.friction:.3f} N·m, noise {result.noise_std[0]:.3f} N·m"
    )
    errors = []
    for meta, rec in runs:
        if meta["trajectory"] in CALIBRATION:
            continue
        fit = BatchEstimator(
            arm, result, com=(0.0, 0.0, 0.0), noise_std=result.noise_std
        ).fit(rec)
        err = (fit.mass - MASS) / MASS
        errors.append(abs(err))
        print(
            f"  {meta['trajectory']:<16} kp {meta['kp']:>3}: {fit.mass:.3f} ± "
            f"{fit.mass_std:.3f} kg ({100 * err:+5.1f} %, "
            f"{abs(fit.mass - MASS) / fit.mass_std:5.1f} σ), valid {fit.valid}"
        )
    print(f"  mean |error| {100 * np.mean(errors):.1f} %  (target ≤ 3 % on every log)")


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
    _product(files, arm)
    logs = [_log(f, arm) for f in files]
    train = [x for x in logs if x[0]["trajectory"] in CALIBRATION]
    test = [x for x in logs if x[0]["trajectory"] not in CALIBRATION]
    for name, load_dependent in (("Coulomb-viscous", False), ("load-dependent", True)):
        cal = _fit(train, load_dependent)
        print(
            f"{name}: gain {cal[0]:.3f}, offset {cal[1]:+.4f} N·m, "
            f"Coulomb {cal[2]:.4f} N·m, viscous {cal[3]:.4f} N·m·s/rad, "
            f"load {cal[4]:.3f}"
        )
        errors = []
        for log in test:
            mass, std = _weigh(log, cal)
            err = (mass - MASS) / MASS
            errors.append(abs(err))
            print(
                f"  {log[0]['trajectory']:<16} kp {log[0]['kp']:>3}: {mass:.3f} kg "
                f"({100 * err:+5.1f} %, {abs(mass - MASS) / std:5.1f} σ)"
            )
        print(
            f"  mean |error| {100 * np.mean(errors):.1f} %  (target ≤ 3 % on every log)"
        )


if __name__ == "__main__":
    main()
