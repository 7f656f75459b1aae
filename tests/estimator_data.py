"""Synthetic recordings made with the exact model, for the estimator tests."""

from __future__ import annotations

import numpy as np

from dynamics import ArmModel, Payload
from estimator import Recording


def static_recording(
    arm: ArmModel,
    poses_deg,
    payload: Payload | None,
    samples_per_pose: int = 20,
    rate: float = 50.0,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
) -> Recording:
    """The arm held still at each pose in turn; torques from ``dynamics``."""
    q = np.repeat(
        np.radians(np.asarray(poses_deg, dtype=float)), samples_per_pose, axis=0
    )
    tau = np.array([arm.joint_torques(x, payload=payload) for x in q])
    if noise_std:
        tau = tau + rng.normal(scale=noise_std, size=tau.shape)
    mass = 0.0 if payload is None else payload.mass
    com = np.zeros(3) if payload is None else payload.com
    truth = {"mass": np.full(len(q), mass), "com": np.tile(com, (len(q), 1))}
    return Recording(np.arange(len(q)) / rate, q, tau, truth=truth)
