"""Servo calibration from a moving arm: :func:`calibrate_moving`.

The static calibration (:func:`estimator.calibrate`) compares held poses; an
arm that keeps moving (a swinging bench, a manoeuvre) has few. Here every
sample where a joint slides (|v| > :data:`SLIDING_SPEED`) is used, with the
Coulomb–viscous friction family (the BAM authors' model m1)::

    τ_joint = g · d · r + o − c · sign(v) − b · v

(r the datasheet reading, d the direction, g the gain, o the offset, c the
Coulomb friction, b the viscous friction plus the motor's back-EMF). The
model's torque τ_joint (the arm and its known payload, with the samples' v
and a) is exact; the reading carries the noise. So the reading is regressed
on the model, r = (τ_joint − o + c · sign(v) + b · v) / (g d), linear in
(1/(g d), −o/(g d), c/(g d), b/(g d)): noise in r then leaves the gain
unbiased, where regressing τ on r would shrink it by the reading's noise
over its spread. The samples at rest give the friction band (the 99th
percentile of what the fitted model leaves there); the scatter of the
sliding samples the noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from dynamics import ArmModel, Payload
from dynamics.servo import ServoCalibration

from .exceptions import NotEnoughData
from .payload_model import point_mass_parameters, regression_data
from .recording import Recording

#: A joint faster than this slides [rad/s]: its friction's sign is its speed's.
SLIDING_SPEED = 0.05


def _model_torque(arm, recording, mass, com):
    data = regression_data(arm, recording)
    pis = point_mass_parameters(np.column_stack([mass, com]).T).T  # (N, 10)
    return data.arm_torque + np.einsum("kji,ki->kj", data.regressor, pis)


def calibrate_moving(
    arm: ArmModel,
    recordings: Sequence[Recording],
    payloads: Sequence[Payload | float | np.ndarray | None] | None = None,
):
    """Fit each joint's gain, direction, offset, Coulomb and viscous friction
    on moving data (module doc); arguments as :func:`estimator.calibrate`.

    Returns:
        A :class:`~estimator.CalibrationResult` (``n_segments``: the sliding
        samples used; ``cv_rms``: leave-one-recording-out [N·m]).

    Raises:
        NotEnoughData: Fewer than 10 sliding samples for a joint.
    """
    from .calibration import CalibrationResult, _payload_series

    payloads = [None] * len(recordings) if payloads is None else list(payloads)
    if len(payloads) != len(recordings):
        raise ValueError(f"{len(payloads)} payloads for {len(recordings)} recordings")
    models, readings, speeds, runs = [], [], [], []
    for i, (recording, payload) in enumerate(zip(recordings, payloads, strict=True)):
        usable = recording.select(~recording.saturated.any(axis=1))
        mass, com = _payload_series(usable, payload)
        models.append(_model_torque(arm, usable, mass, com))
        readings.append(np.asarray(usable.tau))
        speeds.append(
            np.zeros_like(usable.tau) if usable.v is None else np.asarray(usable.v)
        )
        runs.append(np.full(len(usable), i))
    model, reading, speed, run = (
        np.concatenate(x) for x in (models, readings, speeds, runs)
    )
    fitted, noise, residual_rms, cv_rms, used = [], [], [], [], 0
    for j, name in enumerate(arm.joint_names):
        sliding = np.abs(speed[:, j]) > SLIDING_SPEED
        if sliding.sum() < 10:
            raise NotEnoughData(10, int(sliding.sum()), f"sliding samples of {name}")
        used += int(sliding.sum())
        cal = _fit(model[sliding, j], reading[sliding, j], speed[sliding, j])
        left = model[:, j] - _apply(cal, reading[:, j], speed[:, j])
        at_rest = ~sliding
        band = float(np.percentile(np.abs(left[at_rest]), 99)) if at_rest.any() else 0.0
        noise.append(float(np.std(left[sliding])))
        cal = ServoCalibration(
            cal.gain,
            cal.offset,
            band,
            cal.direction,
            cal.coulomb,
            cal.damping,
            noise_std=noise[-1] if noise[-1] > 0 else None,
        )
        fitted.append(cal)
        residual_rms.append(float(np.sqrt(np.mean(left[sliding] ** 2))))
        errors = []
        for i in np.unique(run):
            train, test = sliding & (run != i), sliding & (run == i)
            if train.sum() < 10 or not test.any():
                continue
            held = _fit(model[train, j], reading[train, j], speed[train, j])
            errors.append(
                model[test, j] - _apply(held, reading[test, j], speed[test, j])
            )
        cv_rms.append(
            float(np.sqrt(np.mean(np.concatenate(errors) ** 2))) if errors else np.nan
        )
    # the calibration's own error: what the held-out error exceeds the
    # in-sample one by (as estimator.calibrate)
    fitted = [
        replace(cal, bias_std=float(np.sqrt(max(cv**2 - rms**2, 0.0))))
        if np.isfinite(cv)
        else cal
        for cal, cv, rms in zip(fitted, cv_rms, residual_rms, strict=True)
    ]
    return CalibrationResult(
        calibrations=dict(zip(arm.joint_names, fitted, strict=True)),
        residual_rms=np.array(residual_rms),
        cv_rms=np.array(cv_rms),
        n_poses=len(recordings),
        n_samples=len(reading),
        noise_std=np.array(noise),
        n_segments=used,
    )


def _fit(model, reading, speed) -> ServoCalibration:
    """The regression of the module doc; a friction term fitted negative
    (friction that would push the joint along) is left out and the rest
    fitted again without it."""
    side = np.sign(speed)
    columns = {"slope": model, "level": np.ones_like(model), "c": side, "b": speed}
    while True:
        design = np.column_stack(list(columns.values()))
        coef = dict(
            zip(columns, np.linalg.lstsq(design, reading, rcond=None)[0], strict=True)
        )
        direction = 1 if coef["slope"] > 0 else -1
        coef = {
            k: v * direction for k, v in coef.items()
        }  # d·r = (τ − o + c s + b v)/g
        negative = [k for k in ("c", "b") if k in coef and coef[k] < 0]
        if not negative:
            break
        del columns[negative[0]]
    if not coef["slope"] > 0:
        raise NotEnoughData(2, 1, "the readings do not follow the model's torque")
    gain = 1.0 / coef["slope"]
    return ServoCalibration(
        gain,
        -coef["level"] * gain,
        0.0,
        direction,
        coef.get("c", 0.0) * gain,
        coef.get("b", 0.0) * gain,
    )


def _apply(cal: ServoCalibration, reading, speed) -> np.ndarray:
    """The joint torque the calibration makes of the readings [N·m]."""
    return cal.load_torque(reading, np.sign(speed), speed)
