"""The measurement model every batch estimator shares.

For each sample k, the calibrated servo torque minus the arm's own torque is
the payload's torque, linear in the payload's dynamic parameters π::

    y_k = cal(τ_reading,k) − τ_arm(q_k, v_k, a_k, base_k) = Y_k · π + noise

The payload is modelled as a point mass m at c (tool frame), so π is a
function of θ = (m, cx, cy, cz): ``π(θ) = [m, m c, m (|c|² 1 − c cᵀ)]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from dynamics import ArmModel
from dynamics.exceptions import InvalidInput
from dynamics.servo import ServoCalibration

from .exceptions import BadShape
from .recording import Recording

#: Pinocchio's order of the inertia entries in π, as (row, column).
_INERTIA_ENTRIES = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def point_mass_parameters(theta, module=np):
    """π (10,) of a point mass; ``module`` is numpy or casadi (symbolic θ)."""
    m, c = theta[0], [theta[1], theta[2], theta[3]]
    sq = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    inertia = [m * ((sq if i == j else 0.0) - c[i] * c[j]) for i, j in _INERTIA_ENTRIES]
    entries = [m, m * c[0], m * c[1], m * c[2], *inertia]
    return ca.vertcat(*entries) if module is ca else np.array(entries, dtype=float)


_THETA = ca.SX.sym("theta", 4)
_PI_JACOBIAN = ca.Function(
    "pi_jacobian", [_THETA], [ca.jacobian(point_mass_parameters(_THETA, ca), _THETA)]
)


def parameter_jacobian(theta) -> np.ndarray:
    """∂π/∂θ (10, 4) at θ = (m [kg], c [m])."""
    return np.asarray(_PI_JACOBIAN(np.asarray(theta, dtype=float)))


def calibration_list(
    arm: ArmModel, calibration: Mapping[str, ServoCalibration] | None
) -> list[ServoCalibration]:
    """One calibration per joint of ``arm`` (identity where none is given).

    ``calibration`` may be a mapping joint → ServoCalibration or anything with
    such a mapping as ``.calibrations`` (a :class:`CalibrationResult`).

    Raises:
        InvalidInput: Not a mapping, an unknown joint, or not a ServoCalibration.
    """
    mapping = getattr(calibration, "calibrations", calibration)
    mapping = {} if mapping is None else mapping
    if not isinstance(mapping, Mapping):
        raise InvalidInput("calibration", calibration, "must map joint names")
    for name, value in mapping.items():
        if name not in arm.joint_names or not isinstance(value, ServoCalibration):
            reason = f"needs joints of {list(arm.joint_names)} → ServoCalibration"
            raise InvalidInput("calibration", name, reason)
    return [mapping.get(name, ServoCalibration()) for name in arm.joint_names]


@dataclass(frozen=True)
class RegressionData:
    """Per-sample pieces of the measurement model, stacked.

    Attributes:
        regressor: Y_k (N, nq, 10) [see ``ArmModel.payload_regressor``].
        arm_torque: τ_arm (N, nq) [N·m], the arm without payload.
        reading: The recording's torques (N, nq) [N·m], uncalibrated.
        last_motion: Sign of each joint's last motion (N, nq), as
            :attr:`Recording.last_motion`.
        velocity: Joint velocities (N, nq) [rad/s], for the motor's
            back-EMF (``ServoCalibration.damping``).
    """

    regressor: np.ndarray
    arm_torque: np.ndarray
    reading: np.ndarray
    last_motion: np.ndarray
    velocity: np.ndarray

    def calibrated(self, calibrations: list[ServoCalibration]) -> np.ndarray:
        """Calibrated load torques (N, nq) [N·m], Coulomb and back-EMF taken out."""
        return np.column_stack(
            [
                cal.load_torque(
                    self.reading[:, j], self.last_motion[:, j], self.velocity[:, j]
                )
                for j, cal in enumerate(calibrations)
            ]
        )

    def payload_torque(self, calibrations: list[ServoCalibration]) -> np.ndarray:
        """y_k = calibrated torque − arm torque (N, nq) [N·m]."""
        return self.calibrated(calibrations) - self.arm_torque

    def sensitivity(self, theta) -> np.ndarray:
        """∂(Y_k π(θ))/∂θ stacked: (N, nq, 4)."""
        return self.regressor @ parameter_jacobian(theta)


def regression_data(arm: ArmModel, recording: Recording) -> RegressionData:
    """Evaluate the arm model at every sample of ``recording``."""
    if recording.nq != arm.nq:
        raise BadShape("q", recording.q.shape, f"(N, {arm.nq}) for {arm!r}")
    n = len(recording)
    regressor = np.empty((n, arm.nq, 10))
    arm_torque = np.empty((n, arm.nq))
    for k in range(n):
        args = (
            recording.q[k],
            recording.velocity(k),
            recording.acceleration(k),
            recording.base_motion(k),
        )
        regressor[k] = arm.payload_regressor(*args)
        arm_torque[k] = arm.joint_torques(*args)
    return RegressionData(
        regressor,
        arm_torque,
        np.asarray(recording.tau),
        np.asarray(recording.last_motion),
        np.zeros((n, arm.nq)) if recording.v is None else np.asarray(recording.v),
    )


#: How far the joints may move and still be at one pose [rad]: a few
#: encoder ticks (an AX-18A's tick is 0.005 rad), so that a servo hunting
#: around its goal stays one pose, while a move of the arm starts another.
POSE_RESOLUTION = 0.02


def static_segments(q: np.ndarray, *keys: np.ndarray) -> np.ndarray:
    """A label per sample (N,): a new one whenever the arm leaves its pose.

    Samples are taken in order; a segment ends when any joint is more than
    :data:`POSE_RESOLUTION` from where the segment began, or any of ``keys``
    (e.g. the known load, the run) changes.
    """
    labels = np.zeros(len(q), dtype=int)
    start = 0
    for k in range(1, len(q)):
        moved = np.abs(q[k] - q[start]).max() > POSE_RESOLUTION
        if moved or any(key[k] != key[k - 1] for key in keys):
            start = k
            labels[k] = labels[k - 1] + 1
        else:
            labels[k] = labels[k - 1]
    return labels


#: Base acceleration [m/s²] and angular velocity [rad/s] beyond which the
#: UAV shakes the arm enough to re-seat its gears at every sample.
SHAKING = (0.2, 0.05)


def friction_segments(recording) -> np.ndarray:
    """Segments over which a servo's friction stays put (N,) labels.

    The arm holding a pose on a still UAV keeps its friction: one segment
    per pose (:func:`static_segments`). A shaking UAV re-seats the gears all
    the time (the dither that lets slow up-and-down motion average friction
    out): every such sample is a segment of its own.
    """
    labels = static_segments(np.asarray(recording.q))
    if recording.base is None:
        return labels
    base = np.asarray(recording.base)
    shaking = (np.linalg.norm(base[:, 10:13], axis=1) > SHAKING[0]) | (
        np.linalg.norm(base[:, 4:7], axis=1) > SHAKING[1]
    )
    if not shaking.any():
        return labels
    out = labels.copy()
    out[shaking] = labels.max() + 1 + np.arange(int(shaking.sum()))
    return np.unique(out, return_inverse=True)[1].reshape(-1)


def hold_static_poses(data: RegressionData, labels: np.ndarray) -> RegressionData:
    """``data`` with the arm model held at its mean over each static segment.

    In a segment of several samples (the arm holding a pose on a still UAV,
    :func:`friction_segments`) the regressor and the arm's torque are
    replaced by their segment means; the readings keep their jitter (the
    noise). Within such a segment the joints sit within a few encoder
    ticks: what varies from sample to sample is the encoder flickering
    across a tick edge and the derivative noise of Present Speed, and the
    reading jumps with that flicker (an AX-18A's punch) — controller
    behaviour, not load. Regressing the reading's jitter on the model's
    (errors in variables) puts a spurious slope into the mass: at no load
    about 13 g on the paper's POS(45, 45), against 1 g held.
    """
    counts = np.bincount(labels)
    held = counts[labels] > 1
    if not held.any():
        return data
    regressor, arm_torque = data.regressor.copy(), data.arm_torque.copy()
    regressor[held] = segment_means(data.regressor, labels)[held]
    arm_torque[held] = segment_means(data.arm_torque, labels)[held]
    return replace(data, regressor=regressor, arm_torque=arm_torque)


def pose_groups(q: np.ndarray) -> np.ndarray:
    """A label per row of q (N, nq) [rad], equal for rows at the same pose.

    A row joins the first group whose first row is within
    :data:`POSE_RESOLUTION` on every joint (no grid: two rows a hair apart
    never fall either side of a rounding boundary).
    """
    anchors: list[np.ndarray] = []
    labels = np.empty(len(q), dtype=int)
    for k, row in enumerate(np.asarray(q, dtype=float)):
        for g, anchor in enumerate(anchors):
            if np.abs(row - anchor).max() <= POSE_RESOLUTION:
                labels[k] = g
                break
        else:
            labels[k] = len(anchors)
            anchors.append(row)
    return labels


def identifiable_mask(
    jacobian: np.ndarray, rtol: float = 1e-7
) -> tuple[np.ndarray, int]:
    """Which parameters the stacked sensitivity ``jacobian`` (rows, p) determines.

    Columns are scaled to unit norm (parameters have different units), then a
    parameter is identifiable when its axis has no component along the null
    space (singular values below ``rtol`` × the largest). Returns the mask and
    the numerical rank.
    """
    norms = np.linalg.norm(jacobian, axis=0)
    # columns at round-off level (sin 90° is not exactly 1) are no signal
    live = norms > 1e-10 * max(norms.max(), 1e-300)
    mask = np.zeros(jacobian.shape[1], dtype=bool)
    if not live.any():
        return mask, 0
    scaled = jacobian[:, live] / norms[live]
    # only V is needed: the full U of a long stack would be rows × rows
    _, sing, vt = np.linalg.svd(scaled, full_matrices=scaled.shape[0] < scaled.shape[1])
    sing = np.concatenate([sing, np.zeros(vt.shape[0] - sing.shape[0])])
    null = vt[sing <= rtol * sing[0]]
    rank = int((sing > rtol * sing[0]).sum())
    leak = np.linalg.norm(null, axis=0) if null.size else np.zeros(scaled.shape[1])
    mask[np.flatnonzero(live)] = leak < 1e-6
    return mask, rank


def marginal_covariance(
    info: np.ndarray, rtol: float = 1e-7
) -> tuple[np.ndarray, float]:
    """Pseudo-inverse of an information matrix, and its condition number.

    Columns are scaled to unit diagonal first (the parameters have different
    units); directions with eigenvalues below ``rtol²`` × the largest (the
    same ``rtol`` as :func:`identifiable_mask`'s singular values) are left
    out. The entries of
    identifiable components are then their *marginal* covariance: the null
    directions are orthogonal to them.
    """
    diag = np.diag(info).copy()
    live = diag > 0.0
    cov = np.zeros_like(info)
    if not live.any():
        return cov, float("inf")
    scale = np.sqrt(diag[live])
    scaled = info[np.ix_(live, live)] / np.outer(scale, scale)
    eig = np.linalg.eigvalsh(scaled)
    kept = eig[eig > rtol**2 * eig[-1]]
    pinv = np.linalg.pinv(scaled, rcond=rtol**2, hermitian=True)
    cov[np.ix_(live, live)] = pinv / np.outer(scale, scale)
    return cov, float(kept[-1] / kept[0])


def segment_rows(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The mean row of each segment, (G, ...), labels 0 … G−1."""
    counts = np.bincount(labels)
    flat = values.reshape(len(values), -1)
    sums = np.zeros((len(counts), flat.shape[1]))
    np.add.at(sums, labels, flat)
    return (sums / counts[:, None]).reshape((len(counts), *values.shape[1:]))


def segment_means(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Each row replaced by the mean of its segment's rows (same shape)."""
    return segment_rows(values, labels)[labels]


def gls_chi2(residual, weights, white, held, labels) -> float:
    """``rᵀ Σ⁻¹ r`` under the model of :func:`gls_normal_equations`."""
    r = residual * np.sqrt(weights)
    n = np.bincount(labels).astype(float)[:, None]
    mean = segment_rows(r, labels)
    within = np.sum((r - mean[labels]) ** 2 / white[None, :])
    between = np.sum(n * mean**2 / (white[None, :] + n * held[None, :]))
    return float(within + between)


def gls_normal_equations(design, target, weights, white, held, labels):
    """Normal equations of least squares with a bias held per segment.

    Per joint j the residuals of one static segment g share a bias of
    variance ``held_j`` (friction stuck somewhere in its band) on top of
    white noise of variance ``white_j``: covariance ``white·1 + held·11ᵀ``.
    Its inverse splits each segment into the scatter around the segment's
    mean (weight 1/white) and the mean itself (weight n/(white + n·held)),
    so nothing here cancels numerically.

    Args:
        design: (N, nq, p) rows. target: (N, nq). weights: (N, nq) per-sample
            multipliers (robust loss). white, held: (nq,) [N²·m²].
        labels: (N,) segment of each sample (:func:`static_segments`).

    Returns:
        (p, p) matrix and (p,) vector: ``H`` and ``g`` of ``½ zᵀHz − gᵀz``.
    """
    root = np.sqrt(weights)
    rows = design * root[:, :, None]
    values = target * root
    seg_rows, seg_values = segment_rows(rows, labels), segment_rows(values, labels)
    d_rows, d_values = rows - seg_rows[labels], values - seg_values[labels]
    hess = np.einsum("kjp,j,kjl->pl", d_rows, 1.0 / white, d_rows)
    grad = np.einsum("kjp,j,kj->p", d_rows, 1.0 / white, d_values)
    n = np.bincount(labels).astype(float)[:, None]
    seg_weight = n / (white[None, :] + n * held[None, :])  # (G, nq)
    hess += np.einsum("gjp,gj,gjl->pl", seg_rows, seg_weight, seg_rows)
    grad += np.einsum("gjp,gj,gj->p", seg_rows, seg_weight, seg_values)
    return hess, grad
