"""Servo calibration from runs with known payloads: :func:`calibrate`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics import ArmModel, Payload
from dynamics.servo import ServoCalibration, load_calibration, save_calibration

from .exceptions import NotEnoughData
from .payload_model import (
    point_mass_parameters,
    pose_groups,
    regression_data,
    static_segments,
)
from .recording import Recording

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
            in joint torque [N·m] — a noise level for the estimators.
        n_segments: Static segments (run, pose, load) the fit used.
    """

    calibrations: Mapping[str, ServoCalibration]
    residual_rms: np.ndarray
    cv_rms: np.ndarray
    n_poses: int
    n_samples: int
    noise_std: np.ndarray = None  # type: ignore[assignment]
    n_segments: int = 0

    def save(self, path: str | Path) -> None:
        """Write the calibrations to a JSON file (see ``save_calibration``)."""
        save_calibration(path, self.calibrations)

    @staticmethod
    def load(path: str | Path) -> dict[str, ServoCalibration]:
        """Read calibrations written by :meth:`save` (both estimators take them)."""
        return load_calibration(path)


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


def _fit_joint(reading: np.ndarray, model: np.ndarray) -> ServoCalibration:
    design = np.column_stack([reading, np.ones_like(reading)])
    (slope, offset), *_ = np.linalg.lstsq(design, model, rcond=None)
    if slope == 0.0 or not np.isfinite(slope):
        raise NotEnoughData(2, 1, "the readings do not vary: the gain is undetermined")
    residual = model - (slope * reading + offset)
    friction = float(np.quantile(np.abs(residual), FRICTION_QUANTILE))
    return ServoCalibration(
        gain=abs(float(slope)),
        offset=float(offset),
        friction=friction,
        direction=1 if slope > 0 else -1,
    )


def _means(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    counts = np.bincount(labels)
    return np.column_stack(
        [
            np.bincount(labels, weights=values[:, j]) / counts
            for j in range(values.shape[1])
        ]
    )


def calibrate(
    arm: ArmModel,
    recordings: Sequence[Recording],
    payloads: Sequence[Payload | float | np.ndarray | None] | None = None,
) -> CalibrationResult:
    """Fit each joint's gain, offset, direction and friction band.

    The data are cut into static segments (one pose, one load, one run). On
    each, the model's torque (arm plus the known payload, exactly) and the
    mean servo reading are compared, and ``τ_model ≈ direction·gain·reading
    + offset`` is fitted over the segments. Means, not samples: a servo's
    reading jitters (an AX-18A's compliance controller hunts around its goal)
    and regressing on noisy readings would shrink the gain. What is left per
    segment is the friction held at that pose: the band is the 99th
    percentile of it. The jitter within segments is reported as the noise.
    Include no-load runs and several poses: the gain is fixed by how the
    torque varies, the offset by its level.

    Args:
        arm: The arm model.
        recordings: Runs whose payload is known; leave out the transients
            after a change (:meth:`Recording.between`).
        payloads: Per recording a Payload, a mass [kg] or a per-sample mass
            array (point mass at the tool frame), or None to use that
            recording's ``truth`` (``mass`` and optional ``com``).

    Returns:
        The calibrations with their in-sample and cross-validated errors.
    """
    if not recordings:
        raise NotEnoughData(2, 0, "no recordings")
    payloads = [None] * len(recordings) if payloads is None else list(payloads)
    if len(payloads) != len(recordings):
        raise ValueError(f"{len(payloads)} payloads for {len(recordings)} recordings")
    readings, models, poses, masses, runs = [], [], [], [], []
    for i, (recording, payload) in enumerate(zip(recordings, payloads, strict=True)):
        usable = recording.select(~recording.saturated.any(axis=1))
        mass, com = _payload_series(usable, payload)
        data = regression_data(arm, usable)
        pis = np.array(
            [point_mass_parameters([m, *c]) for m, c in zip(mass, com, strict=True)]
        )
        models.append(data.arm_torque + np.einsum("kji,ki->kj", data.regressor, pis))
        readings.append(data.reading)
        poses.append(usable.q)
        masses.append(mass)
        runs.append(np.full(len(mass), i))
    reading, model, pose, mass, run = (
        np.concatenate(x) for x in (readings, models, poses, masses, runs)
    )
    labels = static_segments(pose, mass, run)
    if labels.max(initial=-1) < 1:
        raise NotEnoughData(
            2, labels.max(initial=-1) + 1, "static segments (pose, load)"
        )
    seg_reading, seg_model = _means(reading, labels), _means(model, labels)
    fitted = [_fit_joint(seg_reading[:, j], seg_model[:, j]) for j in range(arm.nq)]
    jitter = reading - seg_reading[labels]
    gains = np.array([cal.gain for cal in fitted])
    noise_std = gains * np.sqrt(np.mean(jitter**2, axis=0))  # [N·m], joint torque
    predicted = np.column_stack(
        [cal.apply(seg_reading[:, j]) for j, cal in enumerate(fitted)]
    )
    residual_rms = np.sqrt(np.mean((seg_model - predicted) ** 2, axis=0))

    seg_pose = pose_groups(_means(pose, labels))
    groups = np.unique(seg_pose)
    cv_rms = np.full(arm.nq, np.nan)
    if groups.size >= 2:
        errors = np.zeros_like(seg_model)
        for g in groups:
            test = seg_pose == g
            for j in range(arm.nq):
                try:
                    cal = _fit_joint(seg_reading[~test, j], seg_model[~test, j])
                except NotEnoughData:  # the other poses alone fix no gain
                    errors[test, j] = np.nan
                    continue
                errors[test, j] = seg_model[test, j] - cal.apply(seg_reading[test, j])
        cv_rms = np.sqrt(np.nanmean(errors**2, axis=0))
    return CalibrationResult(
        calibrations=dict(zip(arm.joint_names, fitted, strict=True)),
        residual_rms=residual_rms,
        cv_rms=cv_rms,
        n_poses=int(groups.size),
        n_samples=len(reading),
        noise_std=noise_std,
        n_segments=int(labels.max() + 1),
    )
