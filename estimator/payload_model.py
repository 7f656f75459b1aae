"""The measurement model every batch estimator shares.

For each sample k, the calibrated servo torque minus the arm's own torque is
the payload's torque, linear in the payload's dynamic parameters π::

    y_k = cal(τ_reading,k) − τ_arm(q_k, v_k, a_k, base_k) = Y_k · π + noise

The payload is modelled as a point mass m at c (tool frame), so π is a
function of θ = (m, cx, cy, cz): ``π(θ) = [m, m c, m (|c|² 1 − c cᵀ)]``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from dynamics import ArmModel, BaseMotion
from dynamics.exceptions import InvalidInput
from dynamics.servo import ServoCalibration

from .exceptions import BadShape
from .recording import Recording
from .segments import REST_SPEED, friction_side, segment_means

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
        friction_side: The side each joint's Coulomb friction acts on
            (N, nq), −1, 0, +1: the direction term's sign
            (:func:`~estimator.segments.friction_side`).
        side_unknown: (N, nq) where that side is unknown (a joint that does
            not slide under a shaking UAV): the fits widen its band there.
        velocity: Joint velocities (N, nq) [rad/s], for the motor's
            back-EMF (``ServoCalibration.damping``).
    """

    regressor: np.ndarray
    arm_torque: np.ndarray
    reading: np.ndarray
    friction_side: np.ndarray
    side_unknown: np.ndarray
    velocity: np.ndarray

    def calibrated(self, calibrations: list[ServoCalibration]) -> np.ndarray:
        """Calibrated load torques (N, nq) [N·m], the direction term and
        back-EMF taken out (a joint faster than ``REST_SPEED`` slides)."""
        sliding = self.sliding
        return np.column_stack(
            [
                cal.load_torque(
                    self.reading[:, j],
                    self.friction_side[:, j],
                    self.velocity[:, j],
                    sliding[:, j],
                )
                for j, cal in enumerate(calibrations)
            ]
        )

    @property
    def sliding(self) -> np.ndarray:
        """(N, nq) where a joint slides: faster than ``REST_SPEED`` (the rule
        of :func:`~estimator.segments.friction_side`)."""
        return np.abs(self.velocity) > REST_SPEED

    def direction_terms(self, calibrations: list[ServoCalibration]) -> np.ndarray:
        """Each sample's direction term (N, nq) [N·m]: the side times the
        sliding friction where a joint slides, its rest term at rest."""
        sliding = self.sliding
        return np.column_stack(
            [
                cal.direction_term(
                    self.friction_side[:, j], self.velocity[:, j], sliding[:, j]
                )
                for j, cal in enumerate(calibrations)
            ]
        )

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
    # the base rows' motions made in one pass (one at a time they cost twice
    # the model call); without base rows, the one hover motion
    if recording.base is None:
        motions = itertools.repeat(BaseMotion.hover(), n)
    else:
        motions = BaseMotion.from_rows(recording.base)
    for k, motion in enumerate(motions):
        args = (
            recording.q[k],
            recording.velocity(k),
            recording.acceleration(k),
            motion,
        )
        arm_torque[k], regressor[k] = arm.torques_and_regressor(*args)
    # the side the friction acts on: against a sliding joint's velocity, or
    # its last motion; unknown (0) where a shaking UAV re-seated the gears
    side, unknown = friction_side(recording)
    return RegressionData(
        regressor,
        arm_torque,
        np.asarray(recording.tau),
        side,
        unknown,
        np.zeros((n, arm.nq)) if recording.v is None else np.asarray(recording.v),
    )


def half_change(values: np.ndarray) -> np.ndarray:
    """Half the change of each row since the one before (N, ...), 0 for the
    first: what a value that stands for the interval before its sample, or
    was taken at another moment of it, may be off by at that sample."""
    out = np.zeros_like(values, dtype=float)
    out[1:] = 0.5 * np.abs(np.diff(values, axis=0))
    return out


def timing_variance(arm: ArmModel, recording: Recording, data, calibrated):
    """What a moving sample's timing leaves uncertain (N, nq) [N²·m²]: its
    accelerations (:func:`acceleration_std`) and its reading, taken at its
    own moment of the sample's interval (the bus reads each register when
    it gets to it) and so uncertain by half its change since the sample
    before (:func:`half_change`). Where the arm holds still the change is
    the noise, counted already: 0 there. The fits weigh such samples by
    white noise plus this (as a weight on the white).

    Args:
        arm, recording: What ``data`` (:func:`regression_data`) was made of.
        calibrated: The calibrated readings (N, nq) [N·m] (only their
            changes count: a gain is enough).
    """
    acceleration = acceleration_std(arm, recording)
    moving = data.sliding | (acceleration > 0)
    change = np.where(moving, half_change(calibrated), 0.0)
    return acceleration**2 + change**2


def acceleration_std(arm: ArmModel, recording: Recording) -> np.ndarray:
    """The arm's torque uncertainty from the samples' accelerations (N, nq)
    [N·m].

    A servo log's accelerations are derived: differenced from Present Speed
    (the mean over the interval before the sample, not the sample's) or
    filtered from the positions. Each is taken as uncertain by half its
    change since the sample before, σ_a = |a_k − a_{k−1}| / 2 per joint
    (:func:`half_change`; 0 at rest), and that reaches the torque
    through the arm's mass matrix: ``σ_τj² = Σ_i (M_ji σ_ai)²`` (the
    payload's own inertia, unknown, left out). A moving arm's samples
    weigh in the fits by what they are sure of, not as held ones.
    """
    n, nq = len(recording), arm.nq
    out = np.zeros((n, nq))
    if recording.a is None or n < 2:
        return out
    a = np.asarray(recording.a, dtype=float)
    sigma = half_change(a)
    squares: dict[bytes, np.ndarray] = {}  # encoder ticks repeat: M per pose
    q = np.asarray(recording.q, dtype=float)
    for k in np.flatnonzero(sigma.any(axis=1)):
        key = q[k].tobytes()
        if key not in squares:
            squares[key] = np.square(arm.mass_matrix(q[k]))
        out[k] = np.sqrt(squares[key] @ sigma[k] ** 2)
    return out


def hold_static_poses(
    data: RegressionData, windows: np.ndarray, readings: bool = False
) -> RegressionData:
    """``data`` with the arm model held at its mean over each rest window.

    In a window of several samples (the arm at rest,
    :func:`~estimator.segments.rest_windows`) the regressor and the arm's
    torque are replaced by their means; the
    readings keep their jitter (the noise; not with ``readings``, below). At
    rest the joints sit within a
    tick or two: what varies from sample to sample is the encoder flickering
    across a tick edge and the derivative noise of Present Speed, and the
    reading jumps with that flicker (an AX-18A's punch) — controller
    behaviour, not load. Regressing the reading's jitter on the model's
    (errors in variables) puts a spurious slope into the mass: at no load
    about 13 g on the paper's POS(45, 45), against 1 g held. A joint turning
    faster than ``REST_SPEED`` starts a new window at that sample (as the
    online filter restarts its mean), so a moving arm is modelled sample by
    sample, its last fast sample averaged with the rest that follows.

    The model's outputs are averaged, not its inputs: the model is linear in
    π, so exact readings and the held model agree exactly in each window's
    mean, where the model at the window's mean kinematics would be off by
    their second-order spread. The price: a UAV tilting slowly within one
    window (under ``SHAKING``) is averaged too, which widens the noise the
    fit learns (conservative, not biased).

    ``readings``: hold the readings (and the speeds of the back-EMF term)
    too, for a fit in which the reading is a regressor itself (a gain fitted
    with the payload): there the reading's jitter would shrink the gain, the
    same errors in variables from the other side.
    """
    held = {
        "regressor": segment_means(data.regressor, windows),
        "arm_torque": segment_means(data.arm_torque, windows),
    }
    if readings:
        held["reading"] = segment_means(data.reading, windows)
        held["velocity"] = segment_means(data.velocity, windows)
    return replace(data, **held)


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


def mask_covariance(cov: np.ndarray, mask, fixed) -> np.ndarray:
    """``cov`` with NaN where undetermined and 0 where known.

    Rows and columns where ``mask`` is False (the data do not determine that
    component) become NaN; where ``fixed`` (known beforehand), 0.
    """
    cov = cov.copy()
    mask, fixed = np.asarray(mask, dtype=bool), np.asarray(fixed, dtype=bool)
    cov[~mask, :] = np.nan
    cov[:, ~mask] = np.nan
    cov[fixed, :] = 0.0
    cov[:, fixed] = 0.0
    return cov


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
