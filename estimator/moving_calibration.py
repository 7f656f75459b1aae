"""Servo calibration from a moving arm: :func:`calibrate_moving`.

The static calibration (:func:`estimator.calibrate`) compares held poses; an
arm that keeps moving (a swinging bench, a manoeuvre) has few. Here every
sample where a joint slides (|v| > :data:`~estimator.segments.REST_SPEED`,
the estimators' rule) is used, with the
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

With load-dependent friction (the BAM authors' M3: the gears' friction
grows with the torque they transmit) the model gains ``− L · sign(v) ·
|τ_joint|``, one more column of the same regression. BAM's own M3 takes
the friction ∝ |τ_external − τ_motor|, which is 2|τ_joint| for a slowly
moving joint: their ``load_friction_base`` is about L/2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from dynamics import ArmModel, Payload
from dynamics.servo import ServoCalibration

from .exceptions import NotEnoughData, Undetermined
from .payload_model import point_mass_parameters, regression_data
from .recording import Recording
from .segments import REST_SPEED

#: The friction families :func:`calibrate_moving` and
#: :func:`estimator.calibrate` fit, the BAM authors' M1–M4: Coulomb and
#: viscous (M1), Stribeck on top (M2), load-dependent (M3), both (M4).
FRICTION_FAMILIES = ("coulomb", "stribeck", "load", "stribeck-load")

#: The Stribeck speeds [rad/s] and exponents the fits try: BAM's identified
#: speeds (1.1–4.2 rad/s) and exponents (1.2–3.0) lie within.
STRIBECK_GRID = tuple(
    (float(v_s), alpha)
    for v_s in np.geomspace(0.05, 5.0, 11)
    for alpha in (1.0, 2.0, 3.0)
)

#: Why a load-dependent friction of 1 or more is refused.
_LOAD_REASON = (
    "must be < 1 (friction that outgrows the torque it carries); these data do "
    "not determine it: use friction='coulomb', or recordings at more loads"
)


def _model_torque(arm, recording, mass, com):
    """The arm's and its known payload's torque (N, nq) [N·m], and the side
    each joint's friction acts on (the estimators' rule)."""
    data = regression_data(arm, recording)
    pis = point_mass_parameters(np.column_stack([mass, com]).T).T  # (N, 10)
    torque = data.arm_torque + np.einsum("kji,ki->kj", data.regressor, pis)
    return torque, data.friction_side


def calibrate_moving(
    arm: ArmModel,
    recordings: Sequence[Recording],
    payloads: Sequence[Payload | float | np.ndarray | None] | None = None,
    friction: str = "coulomb",
):
    """Fit each joint's gain, direction, offset, Coulomb and viscous friction
    on moving data (module doc); arguments as :func:`estimator.calibrate`.

    ``friction="load"`` fits the load-dependent friction too (the BAM
    authors' M3 family): ``− d·L·|τ_joint|`` more in the model, one more
    column ``sign(v)·|τ_joint|`` in the regression.

    Each recording's held-out error (the fit without it, applied to it) is
    split into what a gain error and a constant bias would leave,
    ``e ≈ δ·τ + b``: the root mean square of δ over the recordings (less
    what the noise alone scatters each δ by, :func:`held_std`) is each
    calibration's
    ``gain_std``, that of b its ``bias_std``, what a new recording's torque
    may be off by throughout.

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
    models, sides, readings, speeds, runs = [], [], [], [], []
    for i, (recording, payload) in enumerate(zip(recordings, payloads, strict=True)):
        usable = recording.select(~recording.saturated.any(axis=1))
        mass, com = _payload_series(usable, payload)
        torque, side = _model_torque(arm, usable, mass, com)
        models.append(torque)
        sides.append(side)
        readings.append(np.asarray(usable.tau))
        speeds.append(
            np.zeros_like(usable.tau) if usable.v is None else np.asarray(usable.v)
        )
        runs.append(np.full(len(usable), i))
    model, side, reading, speed, run = (
        np.concatenate(x) for x in (models, sides, readings, speeds, runs)
    )
    # a family of FRICTION_FAMILIES (calibrate checks)
    load, stribeck = "load" in friction, "stribeck" in friction
    fitted, noise, residual_rms, cv_rms, used = [], [], [], [], 0
    gain_errors, biases = [], []
    for j, name in enumerate(arm.joint_names):
        sliding = np.abs(speed[:, j]) > REST_SPEED
        if sliding.sum() < 10:
            raise NotEnoughData(10, int(sliding.sum()), f"sliding samples of {name}")
        used += int(sliding.sum())
        columns = (model[:, j], reading[:, j], side[:, j], speed[:, j])
        cal = _fit(*(x[sliding] for x in columns), load, stribeck)
        left = model[:, j] - _apply(cal, *columns[1:])
        at_rest = ~sliding
        band = float(np.percentile(np.abs(left[at_rest]), 99)) if at_rest.any() else 0.0
        noise.append(float(np.std(left[sliding])))
        cal = replace(cal, friction=band, noise_std=noise[-1] or None)
        fitted.append(cal)
        residual_rms.append(float(np.sqrt(np.mean(left[sliding] ** 2))))
        errors, deltas, offsets = [], [], []
        for i in np.unique(run):
            train, test = sliding & (run != i), sliding & (run == i)
            if train.sum() < 10 or test.sum() < 2:
                continue
            try:
                held = _fit(*(x[train] for x in columns), load, stribeck)
            except (NotEnoughData, Undetermined):  # the others alone fix none
                continue
            predicted = _apply(held, *(x[test] for x in columns[1:]))
            errors.append(model[test, j] - predicted)
            split = held_out_split(model[test, j], errors[-1])
            if split is not None:
                deltas.append(split[0])
                offsets.append(split[1])
        cv_rms.append(
            float(np.sqrt(np.mean(np.concatenate(errors) ** 2))) if errors else np.nan
        )
        gain_errors.append(held_std(deltas))
        biases.append(held_std(offsets))
    fitted = [
        replace(cal, gain_std=g, bias_std=b)
        for cal, g, b in zip(fitted, gain_errors, biases, strict=True)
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


def held_out_split(model: np.ndarray, error: np.ndarray):
    """A held-out recording's (or pose's) error as a gain error and a bias,
    ``e ≈ δ·τ + b``, over the model's exact torques τ [N·m] (on the
    prediction, its noise would pull δ): ((δ² less its noise scatter², the
    scatter²), the same for b), as :func:`held_std` takes them; None where
    τ does not spread or an error is not finite."""
    if np.ptp(model) <= 0 or not np.isfinite(error).all():
        return None
    design = np.column_stack([model, np.ones_like(model)])
    coef, *_ = np.linalg.lstsq(design, error, rcond=None)
    dof = max(len(error) - 2, 1)
    noise = np.sum((error - design @ coef) ** 2) / dof
    scatter = noise * np.diag(np.linalg.pinv(design.T @ design))
    return (
        (coef[0] ** 2 - scatter[0], scatter[0]),
        (coef[1] ** 2 - scatter[1], scatter[1]),
    )


def held_std(estimates) -> float | None:
    """The std of an error held per recording, from each held-out
    recording's (estimate² − its noise scatter², scatter²): their mean
    weighted by 1/scatter², so that a recording which hardly fixes the
    error (an unloaded run, whose torque barely varies, for a gain) does not
    set it by its noise; ``None`` without any."""
    if not estimates:
        return None
    excess, scatter = np.array(estimates).T
    weights = 1.0 / np.maximum(scatter, 1e-300)
    return float(np.sqrt(max(np.sum(weights * excess) / np.sum(weights), 0.0)))


def _fit(
    model, reading, side, speed, load: bool = False, stribeck: bool = False
) -> ServoCalibration:
    """The regression of the module doc (``load``: with the load-dependent
    column ``side·|τ|``; ``stribeck``: with the Stribeck column
    ``side·exp(−(|v|/v_s)^α)``, its v_s and α the best of
    :data:`STRIBECK_GRID`, the coefficient linear given them)."""
    if not stribeck:
        return _fit_shape(model, reading, side, speed, load, None)[0]
    fits = []
    for shape in STRIBECK_GRID:
        try:
            fits.append(_fit_shape(model, reading, side, speed, load, shape))
        except (NotEnoughData, Undetermined):
            continue
    if not fits:  # every shape fails as the plain fit does: say why
        return _fit_shape(model, reading, side, speed, load, None)[0]
    return min(fits, key=lambda fit: fit[1])[0]


def friction_columns(side, speed, model, load: bool, shape) -> dict:
    """A sliding joint's friction regressors, by the calibration's names:
    ``coulomb`` (the side d), ``viscous`` (v), ``stribeck`` (d·exp(−(|v| /
    v_s)^α), ``shape`` = (v_s [rad/s], α), or None: none) and, with
    ``load``, ``load_friction`` (d·|τ|, τ the model's torque [N·m])."""
    columns = {"coulomb": side, "viscous": speed}
    if shape is not None:
        columns["stribeck"] = side * np.exp(-((np.abs(speed) / shape[0]) ** shape[1]))
    if load:
        columns["load_friction"] = side * np.abs(model)
    return columns


def _fit_shape(model, reading, side, speed, load, shape):
    """One fit of :func:`_fit` (``shape``: (v_s, α) of a Stribeck column, or
    None): (the calibration, its residual sum of squares). A friction term
    fitted negative (friction that would push the joint along) is left out
    and the rest fitted again without it."""
    friction = friction_columns(side, speed, model, load, shape)
    columns = {"slope": model, "level": np.ones_like(model), **friction}
    while True:
        design = np.column_stack(list(columns.values()))
        values = np.linalg.lstsq(design, reading, rcond=None)[0]
        coef = dict(zip(columns, values, strict=True))
        direction = 1 if coef["slope"] > 0 else -1
        coef = {
            k: v * direction for k, v in coef.items()
        }  # d·r = (τ − o + c s + b v)/g
        negative = [k for k in friction if k in coef and coef[k] < 0]
        if not negative:
            break
        del columns[negative[0]]
    if not coef["slope"] > 0:
        raise NotEnoughData(2, 1, "the readings do not follow the model's torque")
    gain = 1.0 / coef["slope"]
    load_friction = coef.get("load_friction", 0.0) * gain
    residual = reading - design @ values
    if "load_friction" in columns:
        # refused where its 2σ interval reaches 1 (no physical value then)
        dof = max(len(reading) - design.shape[1], 1)
        sigma2 = np.sum(residual**2) / dof
        column = list(columns).index("load_friction")
        inverse = np.linalg.pinv(design.T @ design)
        load_std = np.sqrt(sigma2 * inverse[column, column]) * gain
        if not load_friction + 2.0 * load_std < 1.0:
            raise Undetermined("load_friction", load_friction, _LOAD_REASON)
    stribeck = {}
    if "stribeck" in columns:
        stribeck = dict(
            stribeck=coef["stribeck"] * gain,
            stribeck_speed=shape[0],
            stribeck_exponent=shape[1],
        )
    cal = ServoCalibration(
        gain,
        -coef["level"] * gain,
        0.0,
        direction,
        coef.get("coulomb", 0.0) * gain,
        coef.get("viscous", 0.0) * gain,
        load_friction=load_friction,
        **stribeck,
    )
    return cal, float(residual @ residual)


def _apply(cal: ServoCalibration, reading, side, speed) -> np.ndarray:
    """The joint torque the calibration makes of the readings [N·m]."""
    return cal.load_torque(reading, side, speed, np.abs(speed) > REST_SPEED)
