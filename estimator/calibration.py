"""Servo calibration from runs with known payloads: :func:`calibrate`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dynamics import ArmModel, InvalidInput, Payload
from dynamics.servo import (
    ServoCalibration,
    ServoSpec,
    load_calibration,
    save_calibration,
    servo_spec,
)

from .exceptions import NotEnoughData, Undetermined
from .moving_calibration import (
    _LOAD_REASON,
    FRICTION_FAMILIES,
    STRIBECK_GRID,
    calibrate_moving,
    friction_columns,
    held_out_split,
    held_std,
)
from .payload_model import point_mass_parameters, regression_data, timing_variance
from .recording import Recording, check_arm
from .segments import pose_groups, segment_rows, static_segments, within_variance

#: Quantile of |residual| taken as the friction band's half-width: the band
#: should hold nearly every static reading, but one outlier must not set it.
FRICTION_QUANTILE = 0.99


@dataclass(frozen=True)
class CalibrationResult:
    """Fitted servo calibrations and how well they predict unseen poses.

    Attributes:
        calibrations: Joint name → :class:`ServoCalibration`.
        residual_rms: RMS torque residual per joint over the segments [N·m].
        cv_rms: Leave-one-pose-out RMS torque error per joint over the
            segments [N·m] (NaN with fewer than two poses).
        n_poses: Distinct poses in the data.
        n_samples: Samples used.
        noise_std: Jitter of each joint's reading within a static segment,
            in joint torque [N·m] — a noise level for the estimators (each
            calibration carries its joint's as ``noise_std`` too).
        n_segments: Static segments (run, pose, load) the fit used.
    """

    calibrations: Mapping[str, ServoCalibration]
    residual_rms: np.ndarray
    cv_rms: np.ndarray
    n_poses: int
    n_samples: int
    noise_std: np.ndarray
    n_segments: int

    def save(self, path: str | Path) -> None:
        """Write the calibrations to a JSON file (see ``save_calibration``)."""
        save_calibration(path, self.calibrations)

    @staticmethod
    def load(path: str | Path) -> dict[str, ServoCalibration]:
        """Read calibrations written by :meth:`save`: joint name →
        :class:`ServoCalibration`, each with the ``noise_std`` it measured
        (both estimators take them, and that noise by default)."""
        return load_calibration(path)


#: Seconds left out after each load change by default [s]: the simulated
#: servos settle within 1 s of a grasp (the evaluation skips as much).
TRANSIENT = 1.0


def _cut_transients(recordings, payloads, transient: float):
    """The recordings (and per-sample payloads) less ``transient`` seconds
    after each change of the payload's mass within each."""
    out_recs, out_loads = [], []
    for recording, payload in zip(recordings, payloads, strict=True):
        mass, _ = _payload_series(recording, payload)
        changed = np.flatnonzero(np.diff(mass) != 0) + 1
        keep = np.ones(len(recording), dtype=bool)
        for k in changed:
            keep &= ~(
                (recording.t >= recording.t[k])
                & (recording.t < recording.t[k] + transient)
            )
        if keep.all():
            out_recs.append(recording)
            out_loads.append(payload)
            continue
        out_recs.append(recording.select(keep))
        per_sample = payload is not None and not isinstance(payload, Payload)
        per_sample = per_sample and np.ndim(payload) == 1
        out_loads.append(
            np.asarray(payload, dtype=float)[keep] if per_sample else payload
        )
    return out_recs, out_loads


def _payload_series(recording: Recording, payload) -> tuple[np.ndarray, np.ndarray]:
    n = len(recording)
    if payload is None:
        truth = recording.truth or {}
        if "mass" not in truth:
            raise ValueError(
                "a recording has no truth['mass'] and no payload was given"
            )
        mass = np.asarray(truth["mass"], dtype=float).reshape(n)
        com = np.asarray(truth.get("com", np.zeros((n, 3))), dtype=float).reshape(n, 3)
    elif isinstance(payload, Payload):
        mass, com = np.full(n, payload.mass), np.tile(payload.com, (n, 1))
    else:
        mass = np.broadcast_to(np.asarray(payload, dtype=float), (n,)).copy()
        com = np.zeros((n, 3))
    if (mass < 0).any() or not np.isfinite(mass).all():
        raise ValueError(f"payload masses must be finite and ≥ 0, got {mass}")
    return mass, com


#: Sliding samples a joint needs for its sliding friction to be fitted.
MIN_SLIDING = 20


def _sliding_friction(
    cal: ServoCalibration, j: int, slides, load: bool, stribeck: bool = False
):
    """``cal`` with joint j's sliding friction fitted on the samples where it
    slides, the gain, offset and back-EMF of the holds fixed: what the
    calibrated reading exceeds the model's torque by there, ``d·coulomb +
    d·load_friction·|τ| + b·v`` (d the sign of v; ``load``: with the
    load-dependent term; ``stribeck``: with the Stribeck term, its speed and
    exponent the best of ``STRIBECK_GRID``), regressed by weighted least
    squares (each sample by its noise and its timing, as the batch fit
    weighs it) with every term
    ≥ 0 (friction opposes the motion). The holds' direction term stays as
    their ``hold``. Unchanged with fewer than :data:`MIN_SLIDING` samples."""
    rows = []
    for data, model, timing in slides:
        sliding = data.sliding[:, j]
        if not sliding.any():
            continue
        reading, spread = data.reading[:, j], timing[:, j]
        rows.append(
            np.column_stack(
                [
                    model[:, j],
                    reading,
                    data.friction_side[:, j],
                    data.velocity[:, j],
                    spread,
                ]
            )[sliding]
        )
    if not rows or sum(len(r) for r in rows) < MIN_SLIDING:
        return cal
    model, reading, side, speed, spread = np.concatenate(rows).T
    excess = (
        cal.direction * cal.gain * reading + cal.offset - cal.damping * speed - model
    )
    weight = 1.0 / np.sqrt((cal.noise_std or 0.0) ** 2 + spread + 1e-12)
    shapes = STRIBECK_GRID if stribeck else (None,)
    fits = [
        _weighted_friction(excess, weight, side, speed, model, load, shape)
        for shape in shapes
    ]
    coef, _, shape = min(fits, key=lambda fit: fit[1])
    load_friction = coef.get("load_friction", cal.load_friction)
    if not load_friction < 1.0:
        raise Undetermined("load_friction", load_friction, _LOAD_REASON)
    extra = {}
    if "stribeck" in coef:
        extra = dict(
            stribeck=float(coef["stribeck"]),
            stribeck_speed=shape[0],
            stribeck_exponent=shape[1],
        )
    return replace(
        cal,
        hold=cal.rest_term,
        coulomb=float(coef.get("coulomb", 0.0)),
        damping=cal.damping + float(coef.get("viscous", 0.0)),
        load_friction=float(load_friction),
        **extra,
    )


def _weighted_friction(excess, weight, side, speed, model, load, shape):
    """One weighted fit of :func:`_sliding_friction` (``shape``: the
    Stribeck (v_s, α), or None): (coefficients by name, weighted residual
    sum of squares, shape). Negative terms are left out one by one."""
    columns = friction_columns(side, speed, model, load, shape)
    coef = np.zeros(0)
    while columns:
        design = np.column_stack(list(columns.values())) * weight[:, None]
        coef, *_ = np.linalg.lstsq(design, excess * weight, rcond=None)
        negative = [k for k, c in zip(columns, coef, strict=True) if c < 0]
        if not negative:
            break
        del columns[negative[0]]
    fitted = dict(zip(columns, coef if columns else [], strict=True))
    left = excess * weight
    if columns:
        left = left - np.column_stack(list(columns.values())) * weight[:, None] @ coef
    return fitted, float(left @ left), shape


def _back_emf(arm: ArmModel, servos) -> np.ndarray:
    """Each joint's datasheet back-EMF [N·m·s/rad] (zeros without servos,
    and for a servo read by its current or PWM duty: decoded through the DC
    motor, those readings hold the back-EMF already)."""
    if servos is None:
        return np.zeros(arm.nq)
    servos = list(servos)
    if len(servos) != arm.nq:
        raise InvalidInput("servos", servos, f"needs one per joint ({arm.nq})")
    specs = []
    for servo in servos:
        if not isinstance(servo, str | ServoSpec):
            raise InvalidInput("servos", servo, "needs ServoSpec or servo names")
        specs.append(servo_spec(servo))  # names in any case; unknown: listed
    return np.array(
        [spec.back_emf if spec.reading == "load" else 0.0 for spec in specs]
    )


def _fit_joint(
    reading: np.ndarray, model: np.ndarray, motion=None, load: bool = False
) -> ServoCalibration:
    """Fit ``model ≈ direction·gain·reading + offset − coulomb·motion`` over
    segments (``load``: ``− load_friction·motion·|model|`` too).

    The reading is regressed on the model, ``reading = (model − offset +
    coulomb·motion + load_friction·motion·|model|) / (direction·gain)``: the
    model's torque is exact and the readings carry the friction each
    segment holds, so the other way round that scatter would shrink the
    gain (errors in variables: on a servo whose stuck gears hold a third of
    the load, by a factor of four). ``motion`` is each segment's mean
    friction side (the direction term's sign,
    :func:`~estimator.segments.friction_side`). Where the segments were
    reached both ways the direction term is fitted, of either sign (negative:
    ``ServoCalibration.hold``), and the load-dependent one where the data
    show it: positive, beyond twice its standard error.
    """
    motion = None if motion is None else np.asarray(motion, dtype=float)
    columns = {"slope": model, "level": np.ones_like(model)}
    if motion is not None and np.ptp(motion) > 0.5:
        columns["coulomb"] = motion
        if load:
            columns["load_friction"] = motion * np.abs(model)
    while True:
        design = np.column_stack(list(columns.values()))
        coef, *_ = np.linalg.lstsq(design, reading, rcond=None)
        dof = max(len(reading) - design.shape[1], 1)
        sigma2 = np.sum((reading - design @ coef) ** 2) / dof
        std_error = np.sqrt(sigma2 * np.diag(np.linalg.pinv(design.T @ design)))
        # in joint torque: each coefficient over the slope's (its sign the
        # direction's). The rest term stays, of either sign (a joint may stop
        # short of its equilibrium or coast past it): left out, what it holds
        # would bias the gain. The load-dependent one is left out unless the
        # data show it, positive (physical) beyond twice its standard error
        in_torque = zip(columns, coef / coef[0], std_error / abs(coef[0]), strict=True)
        weak = [k for k, c, e in in_torque if k == "load_friction" and not c > 2.0 * e]
        if not weak:
            break
        del columns[weak[-1]]
    coef = dict(zip(columns, coef, strict=True))
    slope = coef["slope"]
    if slope == 0.0 or not np.isfinite(slope):
        raise NotEnoughData(2, 1, "the readings do not vary: the gain is undetermined")
    load_friction = coef.get("load_friction", 0.0) / slope
    if not load_friction < 1.0:
        raise Undetermined("load_friction", load_friction, _LOAD_REASON)
    # held still, the fit sees the rest term; the sliding friction it stands
    # for where positive (static holds show no sliding)
    rest = float(coef.get("coulomb", 0.0) / slope)
    cal = ServoCalibration(
        gain=1.0 / abs(float(slope)),
        offset=-float(coef["level"] / slope),
        direction=1 if slope > 0 else -1,
        coulomb=max(rest, 0.0),
        load_friction=float(load_friction),
        hold=rest if rest < 0 else None,
    )
    held = model - cal.load_torque(reading, 0.0 if motion is None else motion)
    friction = float(np.quantile(np.abs(held), FRICTION_QUANTILE))
    return replace(cal, friction=friction)


def calibrate(
    arm: ArmModel,
    recordings: Sequence[Recording],
    payloads: Sequence[Payload | float | np.ndarray | None] | None = None,
    servos: Sequence[ServoSpec | str] | None = None,
    *,
    moving: bool = False,
    transient: float = TRANSIENT,
    friction: str = "coulomb",
) -> CalibrationResult:
    """Fit each joint's gain, offset, direction and friction band.

    The ``transient`` seconds after each load change (where the payloads
    say the mass changed within a recording) are left out first: the
    servos are still catching the new load there, and their readings would
    widen the friction band and bias the fit.

    ``moving=True`` fits on the samples where the joints slide instead, with
    Coulomb and viscous friction (:func:`estimator.moving_calibration.
    calibrate_moving`): for a bench or a manoeuvre that never holds still.

    The held samples (no joint faster than ``REST_SPEED``) are cut into
    static segments (one load, one run, the joints still:
    :func:`~estimator.segments.static_segments`). On each, the model's
    torque (arm plus the known payload, exactly) and the mean servo reading
    are compared, and ``τ_model ≈ direction·gain·reading + offset − hold·d``
    is fitted over the segments, d the side of the joint's last motion (the
    estimators' rule, :func:`~estimator.segments.friction_side`; a
    segment's d is its mean) where segments were reached both ways: a
    servo whose controller stops short reads high after a lift (the paper's
    MX-28), one whose rotor coasts past reads low (a heavy-rotored MX-106).
    Means, not samples: a servo's reading jitters (an AX-18A's compliance
    controller hunts around its goal), and each segment's mean stands for
    its samples; the readings are regressed on the model (exact), so that
    neither their jitter nor the friction each segment holds shrinks the
    gain (:func:`_fit_joint`). What is left per segment is the friction held
    at that pose: the band is the 99th percentile of it. The jitter within
    segments is reported as the noise. The samples where a joint slides
    (the moves between holds) then give its sliding friction, the gain and
    offset held (:func:`_sliding_friction`). Include no-load runs and
    several poses: the gain is fixed by how the torque varies, the offset
    by its level. Given servos read by their Present Load (a duty), each
    joint's ``damping`` (the motor's back-EMF) is ``gain · spec.back_emf``,
    from the datasheet, and the fit is on the reading less it (a current or
    PWM reading holds it already).

    Args:
        arm: The arm model.
        recordings: Runs whose payload is known.
        payloads: Per recording a Payload, a mass [kg] or a per-sample mass
            array (point mass at the tool frame), or None to use that
            recording's ``truth`` (``mass`` and optional ``com``).
        servos: The joints' servos, one per joint: :class:`ServoSpec` or a
            name (``"MX-28"``, ``"mx-106"``: :func:`dynamics.servo.servo_spec`);
            None: no back-EMF term (``damping`` 0).
        transient: Seconds cut after each load change [s], ≥ 0.
        friction: The friction family (``FRICTION_FAMILIES``, the BAM
            authors' M1–M4): ``"coulomb"`` (Coulomb and viscous, M1),
            ``"stribeck"`` (a friction that grows as a sliding joint slows,
            M2: ``stribeck``, its speed and exponent fitted over a grid),
            ``"load"`` (a Coulomb friction that grows with the torque the
            gears carry, M3: ``load_friction``; on static holds it needs each
            pose reached both ways at several loads, and is kept where the
            data show it) or ``"stribeck-load"`` (both, M4). Their M5 and M6
            (directional and quadratic load friction) split the gears'
            torque into the motor's and the load's, which the readings give
            only as one: not fitted.

    Returns:
        The calibrations with their in-sample and cross-validated errors.
    """
    if not recordings:
        raise NotEnoughData(2, 0, "no recordings")
    payloads = [None] * len(recordings) if payloads is None else list(payloads)
    if len(payloads) != len(recordings):
        raise ValueError(f"{len(payloads)} payloads for {len(recordings)} recordings")
    if not (np.isfinite(transient) and transient >= 0):
        raise ValueError(f"transient {transient!r} must be ≥ 0 [s]")
    for recording in recordings:
        check_arm(recording, arm)
    if friction not in FRICTION_FAMILIES:
        raise InvalidInput(
            "friction", friction, f"one of {', '.join(FRICTION_FAMILIES)}"
        )
    recordings, payloads = _cut_transients(recordings, payloads, transient)
    if moving:  # the fitted viscous term holds the back-EMF too
        return calibrate_moving(arm, recordings, payloads, friction)
    load, stribeck = "load" in friction, "stribeck" in friction
    back_emf = _back_emf(arm, servos)
    readings, models, poses, masses, runs, motions, speeds = ([] for _ in range(7))
    slides = []  # the sliding samples, for the sliding friction
    for i, (recording, payload) in enumerate(zip(recordings, payloads, strict=True)):
        usable = recording.select(~recording.saturated.any(axis=1))
        mass, com = _payload_series(usable, payload)
        data = regression_data(arm, usable)
        pis = point_mass_parameters(np.column_stack([mass, com]).T).T  # (N, 10)
        # held poses only: a joint that slides (a move between poses) is
        # the moving calibration's (its torque rests on accelerations
        # differenced from Present Speed); its side is kept for the holds
        # after it (friction_side, on every sample)
        held = ~data.sliding.any(axis=1)
        model = data.arm_torque + np.einsum("kji,ki->kj", data.regressor, pis)
        slides.append((usable, data, model))
        models.append(model[held])
        readings.append(data.reading[held])
        motions.append(data.friction_side[held])
        speeds.append(data.velocity[held])
        poses.append(usable.q[held])
        masses.append(mass[held])
        runs.append(np.full(int(held.sum()), i))
    reading, model, pose, mass, run, motion, speed = (
        np.concatenate(x)
        for x in (readings, models, poses, masses, runs, motions, speeds)
    )
    labels = static_segments(pose, mass, run)
    if labels.max(initial=-1) < 1:
        raise NotEnoughData(
            2, labels.max(initial=-1) + 1, "static segments (pose, load)"
        )
    seg_model = segment_rows(model, labels)
    seg_motion = segment_rows(motion, labels)

    def fit(readings):
        seg = segment_rows(readings, labels)
        cals = [
            _fit_joint(seg[:, j], seg_model[:, j], seg_motion[:, j], load)
            for j in range(arm.nq)
        ]
        return seg, cals

    seg_reading, fitted = fit(reading)
    effective = reading
    if back_emf.any():
        # fitted again on the reading less what back-EMF takes, in reading
        # units (servo sense: the fit before gives each joint's direction)
        for _ in range(3):
            direction = np.array([cal.direction for cal in fitted])
            effective = reading - direction * back_emf * speed
            seg_reading, fitted = fit(effective)
            if all(c.direction == d for c, d in zip(fitted, direction, strict=True)):
                break
        else:
            raise NotEnoughData(
                2, 1, "each joint's direction flips with the back-EMF taken out"
            )
        fitted = [
            replace(cal, damping=cal.gain * be)
            for cal, be in zip(fitted, back_emf, strict=True)
        ]
    gains = np.array([cal.gain for cal in fitted])
    # the readings' jitter within segments, in joint torque [N·m]
    noise_std = gains * np.sqrt(within_variance(effective, labels))
    predicted = np.column_stack(
        [
            cal.load_torque(seg_reading[:, j], seg_motion[:, j])
            for j, cal in enumerate(fitted)
        ]
    )
    residual_rms = np.sqrt(np.mean((seg_model - predicted) ** 2, axis=0))

    seg_pose = pose_groups(segment_rows(pose, labels))
    groups = np.unique(seg_pose)
    cv_rms = np.full(arm.nq, np.nan)
    gain_errors: list[list] = [[] for _ in range(arm.nq)]
    if groups.size >= 2:
        errors = np.zeros_like(seg_model)
        for g in groups:
            test = seg_pose == g
            for j in range(arm.nq):
                train = ~test
                try:
                    cal = _fit_joint(
                        seg_reading[train, j],
                        seg_model[train, j],
                        seg_motion[train, j],
                        load,
                    )
                except (NotEnoughData, Undetermined):  # the others alone fix none
                    errors[test, j] = np.nan
                    continue
                held_out = cal.load_torque(seg_reading[test, j], seg_motion[test, j])
                errors[test, j] = seg_model[test, j] - held_out
                if test.sum() >= 3:  # loads enough at the pose to see a gain
                    split = held_out_split(seg_model[test, j], errors[test, j])
                    if split is not None:
                        gain_errors[j].append(split[0])
        cv_rms = np.sqrt(np.nanmean(errors**2, axis=0))
    # each calibration carries the noise it measured and its own error,
    # through its file too: what the cross-validated error exceeds the
    # in-sample one by (the friction held per pose, in both, is the noise
    # model's already; the excess is the fitted gain's and offset's error)
    own = np.sqrt(np.maximum(cv_rms**2 - residual_rms**2, 0.0))
    # and the gain error a pose it was not fitted on shows (held per
    # recording: the batch fit's σ takes it, the more the heavier the load)
    fitted = [
        replace(
            cal,
            noise_std=float(s) if s > 0 else None,
            bias_std=float(b) if np.isfinite(b) else None,
            gain_std=held_std(g),
        )
        for cal, s, b, g in zip(fitted, noise_std, own, gain_errors, strict=True)
    ]
    # each sliding sample weighed by its timing, the readings at the holds'
    # gains (the timing of the batch fit, payload_model.timing_variance)
    slides = [
        (data, model, timing_variance(arm, rec, data, data.reading * gains))
        for rec, data, model in slides
    ]
    fitted = [
        _sliding_friction(cal, j, slides, load, stribeck)
        for j, cal in enumerate(fitted)
    ]
    return CalibrationResult(
        calibrations=dict(zip(arm.joint_names, fitted, strict=True)),
        residual_rms=residual_rms,
        cv_rms=cv_rms,
        n_poses=int(groups.size),
        n_samples=len(reading),
        noise_std=noise_std,
        n_segments=int(labels.max() + 1),
    )
