"""Gear friction with stiction, solved at the velocity level: :func:`friction_step`.

Each joint is either sliding (Coulomb friction ``−F_c sign(v)``) or stuck. A
joint at rest stays stuck while the friction torque needed to keep it at
rest is within its break-away limit ``F_s`` (coupled through the mass matrix:
holding one joint changes what the others need). This is what lets a
Dynamixel hold a wrong equilibrium — the hysteresis and the stepped load the
paper saw when the UAV shook at 2 Hz.
"""

from __future__ import annotations

import numpy as np

#: Below this speed a joint counts as at rest [rad/s].
STUCK_SPEED = 1e-4


def _inverse(mass: np.ndarray) -> np.ndarray:
    # the paper's arm has two joints: a closed form beats LAPACK's overhead
    if mass.shape == (2, 2):
        a, b, c, d = mass[0, 0], mass[0, 1], mass[1, 0], mass[1, 1]
        return np.array([[d, -b], [-c, a]]) / (a * d - b * c)
    return np.linalg.inv(mass)


def friction_step(mass, force, v, dt, coulomb, stiction):
    """One semi-implicit step of ``M v̇ = force + τ_friction``.

    Args:
        mass: Joint-space mass matrix (nq, nq) [kg·m²].
        force: Every torque but friction (nq,) [N·m].
        v: Joint velocities now (nq,) [rad/s].
        dt: Step [s].
        coulomb: Sliding friction per joint (nq,) [N·m].
        stiction: Break-away friction per joint (nq,) [N·m], ≥ coulomb.

    Returns:
        (friction torque (nq,) [N·m], velocities after the step (nq,)
        [rad/s], which joints friction holds at rest (nq,) bool). On a step
        where a sliding joint stops, the friction is the one consistent
        with the velocities returned (``M (v_next − free) / dt``), the
        stop's coupling into the other joints included.
    """
    inverse = _inverse(mass)
    free = v + dt * (inverse @ force)  # velocities with no friction
    moving = np.abs(v) >= STUCK_SPEED
    friction = np.where(moving, -coulomb * np.sign(v), 0.0)
    stuck = ~moving
    while stuck.any():
        held = np.flatnonzero(stuck)
        base = free + dt * (inverse @ friction)  # friction is 0 where held
        if held.size == len(v):  # all at rest: holding needs M·(−free/dt)
            needed = -(mass @ base) / dt
        elif held.size == 1:
            needed = -base[held] / (dt * inverse[held[0], held[0]])
        else:
            needed = np.linalg.solve(inverse[np.ix_(held, held)], -base[held] / dt)
        excess = np.abs(needed) - stiction[held]
        if (excess <= 0).all():
            friction[held] = needed
            break
        # the joint furthest beyond its limit breaks away first; sliding, its
        # friction still opposes the way it goes, as the holding torque did
        k = int(np.argmax(excess))
        stuck[held[k]] = False
        friction[held[k]] = np.sign(needed[k]) * coulomb[held[k]]
    v_next = free + dt * (inverse @ friction)
    # a sliding joint that friction would push through zero stops instead
    crossed = (np.abs(v) >= STUCK_SPEED) & (v * v_next < 0)
    if crossed.any():
        v_next[crossed] = 0.0
        # the friction that stopped it is what that took, not the whole
        # Coulomb torque: the one consistent with the velocities it leaves.
        # The stop is local (the other joints keep their velocities, where an
        # impulse solved through M would change them too), so for that one
        # step their friction carries the stop's coupling M_ij Δv_j / dt; it
        # averages out over a limit cycle (tests/test_simulation.py)
        friction = mass @ (v_next - free) / dt
    return friction, v_next, stuck
