"""The Cramér–Rao bound on the payload estimate: :func:`cramer_rao_bound`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dynamics import ArmModel, Payload

from .payload_model import (
    identifiable_mask,
    marginal_covariance,
    mask_covariance,
    regression_data,
)
from .recording import Recording


def _truth(recording: Recording, payload: Payload | None) -> np.ndarray:
    if payload is not None:
        return np.array([payload.mass, *payload.com])
    truth = recording.truth or {}
    if "mass" not in truth:
        raise ValueError("give payload=, or a recording with truth['mass']")
    com = truth.get("com", np.zeros((len(recording), 3)))
    return np.array([float(np.mean(truth["mass"])), *np.mean(com, axis=0)])


def cramer_rao_bound(
    arm: ArmModel,
    recording: Recording,
    noise_std: float | Sequence[float],
    payload: Payload | None = None,
    fixed: Sequence[bool] = (False, False, False, False),
) -> np.ndarray:
    """Lower bound on the covariance of any unbiased estimate of θ = (m, c).

    With τ = Y π(θ) + ε, ε ~ N(0, diag(σ²)) independent per sample and joint,
    the Fisher information is ``F = Σ_k J_kᵀ Σ⁻¹ J_k`` with
    ``J_k = Y_k ∂π/∂θ`` at the true θ, and ``Cov(θ̂) ⪰ F⁻¹``. Friction is a
    bounded bias, outside this bound.

    Args:
        arm: The arm model.
        recording: The poses and motions (its torques are not used).
        noise_std: Torque noise per joint [N·m] (scalar or (nq,)).
        payload: The true payload; default: the recording's ``truth``
            (mean mass and centre of mass).
        fixed: Components known beforehand (m, cx, cy, cz): the bound is then
            the one of the others given these (zero rows and columns).

    Returns:
        4×4 bound over (m [kg], cx, cy, cz [m]); rows and columns of
        components the poses cannot identify are NaN.
    """
    theta = _truth(recording, payload)
    sigma = np.broadcast_to(np.asarray(noise_std, dtype=float), (arm.nq,))
    if not (sigma > 0).all():
        raise ValueError(f"noise_std must be > 0, got {noise_std!r}")
    sens = regression_data(arm, recording).sensitivity(theta) / sigma[None, :, None]
    known = np.asarray(fixed, dtype=bool).reshape(4)
    sens[:, :, known] = 0.0
    stacked = sens.reshape(-1, 4)
    mask, _ = identifiable_mask(stacked)
    if theta[0] <= 0.0:
        mask[1:] = False
    bound, _ = marginal_covariance(stacked.T @ stacked)
    return mask_covariance(bound, mask, known)
