"""Synthetic recordings made with the exact model, for the estimator tests."""

from __future__ import annotations

import numpy as np

from dynamics import ArmModel, Payload
from estimator import Recording
from estimator.motion import MOTION_THRESHOLD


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


def motion_signs(q, threshold=MOTION_THRESHOLD):
    """d and q_last per sample of a sequence of processed q (N, nq), as the
    step keeps them (a Schmitt trigger): the first sample sets q_last; then
    where |q − q_last| > threshold, d ← sign(q − q_last) and q_last ← q, and
    elsewhere both are kept. So d is 0 until a joint has moved more than the
    threshold in all, and a flicker smaller than it changes nothing."""
    d, q_last, signs, lasts = np.zeros(q.shape[1]), q[0], [], []
    for qk in q:
        step = qk - q_last
        moved = np.abs(step) > threshold
        d, q_last = np.where(moved, np.sign(step), d), np.where(moved, qk, q_last)
        signs.append(d)
        lasts.append(q_last)
    return np.array(signs), np.array(lasts)


def swing_recording(
    arm: ArmModel,
    mass: float,
    seed: int,
    noise_std: float,
    n: int = 1500,
    rate: float = 100.0,
) -> Recording:
    """A one-joint arm swinging ±0.8 rad at 0.4 Hz with ``mass`` [kg] at
    the tool frame: exact kinematics, the joint torques [N·m] as ``tau``
    with white noise of ``noise_std`` [N·m] (seeded), ``truth["mass"]``.
    A test turns the torques into its servo's readings."""
    t = np.arange(n) / rate
    w = 2 * np.pi * 0.4
    q = (0.8 * np.sin(w * t))[:, None]
    v = (0.8 * w * np.cos(w * t))[:, None]
    a = (-0.8 * w**2 * np.sin(w * t))[:, None]
    load = Payload(mass)
    tau = np.array(
        [arm.joint_torques(q[k], v[k], a[k], payload=load) for k in range(n)]
    )
    tau += noise_std * np.random.default_rng(seed).standard_normal(tau.shape)
    return Recording(t=t, q=q, tau=tau, v=v, a=a, truth={"mass": np.full(n, mass)})
