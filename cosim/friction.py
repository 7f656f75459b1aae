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


def _matvec(m: list, x: list) -> list:
    if len(x) == 2:  # the paper's arm
        x0, x1 = x
        return [r0 * x0 + r1 * x1 for r0, r1 in m]
    return [sum([mij * xj for mij, xj in zip(row, x, strict=True)]) for row in m]


def _inverse(m: list) -> list:
    # the paper's arm has two joints: a closed form beats LAPACK's overhead
    if len(m) == 2:
        (a, b), (c, d) = m
        det = a * d - b * c
        return [[d / det, -b / det], [-c / det, a / det]]
    return np.linalg.inv(np.array(m)).tolist()


def _sign(x: float) -> float:
    return (x > 0) - (x < 0)


def friction_step(mass, force, v, dt, coulomb, stiction):
    """One semi-implicit step of ``M v̇ = force + τ_friction``.

    Args:
        mass: Joint-space mass matrix (nq, nq) [kg·m²].
        force: Every torque but friction (nq,) [N·m].
        v: Joint velocities now (nq,) [rad/s].
        dt: Step [s].
        coulomb: Sliding friction per joint (nq,) [N·m] (an array or a list).
        stiction: Break-away friction per joint (nq,) [N·m], ≥ coulomb.

    Returns:
        (friction torque (nq,) [N·m], velocities after the step (nq,)
        [rad/s], which joints friction holds at rest (nq,) bool). On a step
        where a sliding joint stops, the friction is the one consistent
        with the velocities returned (``M (v_next − free) / dt``), the
        stop's coupling into the other joints included.
    """
    # plain floats: a handful of joints, every simulation step, where
    # numpy's per-call overhead would be most of the cost
    m, v = np.asarray(mass, dtype=float).tolist(), np.asarray(v, dtype=float).tolist()
    if not isinstance(coulomb, list):  # a caller stepping often passes lists
        coulomb = np.asarray(coulomb, dtype=float).tolist()
    if not isinstance(stiction, list):
        stiction = np.asarray(stiction, dtype=float).tolist()
    inverse = _inverse(m)
    free = [
        vi + dt * ai
        for vi, ai in zip(
            v, _matvec(inverse, np.asarray(force, dtype=float).tolist()), strict=True
        )
    ]
    moving = [abs(vi) >= STUCK_SPEED for vi in v]
    friction = [
        -c * _sign(vi) if mv else 0.0
        for c, vi, mv in zip(coulomb, v, moving, strict=True)
    ]
    stuck = [not mv for mv in moving]
    if any(stuck):
        _hold(m, inverse, free, dt, stuck, friction, coulomb, stiction)
    v_next = [
        fi + dt * ai for fi, ai in zip(free, _matvec(inverse, friction), strict=True)
    ]
    # a sliding joint that friction would push through zero stops instead
    # (one without friction has none to stop it: it turns as it is pushed)
    crossed = [
        mv and c > 0 and vi * vn < 0
        for mv, c, vi, vn in zip(moving, coulomb, v, v_next, strict=True)
    ]
    if any(crossed):
        v_next = [0.0 if c else vn for c, vn in zip(crossed, v_next, strict=True)]
        # the friction that stopped it is what that took, not the whole
        # Coulomb torque: the one consistent with the velocities it leaves.
        # The stop is local (the other joints keep their velocities, where an
        # impulse solved through M would change them too), so for that one
        # step their friction carries the stop's coupling M_ij Δv_j / dt; it
        # averages out over a limit cycle (tests/test_simulation.py)
        change = _matvec(m, [vn - fi for vn, fi in zip(v_next, free, strict=True)])
        friction = [x / dt for x in change]
    return np.array(friction), np.array(v_next), np.array(stuck)


def _hold(m, inverse, free, dt, stuck, friction, coulomb, stiction) -> None:
    """The joints at rest that friction holds (``stuck``, updated in place)
    and the friction on each (``friction``, in place)."""
    n = len(free)
    while any(stuck):
        held = [i for i in range(n) if stuck[i]]
        push = _matvec(inverse, friction)  # friction is 0 where held
        base = [fi + dt * p for fi, p in zip(free, push, strict=True)]
        if len(held) == n:  # all at rest: holding needs M·(−free/dt)
            needed = [-x / dt for x in _matvec(m, base)]
        elif len(held) == 1:
            i = held[0]
            needed = [-base[i] / (dt * inverse[i][i])]
        else:
            block = np.array([[inverse[i][j] for j in held] for i in held])
            rhs = np.array([-base[i] / dt for i in held])
            needed = np.linalg.solve(block, rhs).tolist()
        excess = [abs(x) - stiction[i] for x, i in zip(needed, held, strict=True)]
        if all(e <= 0 for e in excess):
            for x, i in zip(needed, held, strict=True):
                friction[i] = x
            return
        # the joint furthest beyond its limit breaks away first; sliding, its
        # friction still opposes the way it goes, as the holding torque did
        k = max(range(len(held)), key=excess.__getitem__)
        stuck[held[k]] = False
        friction[held[k]] = _sign(needed[k]) * coulomb[held[k]]
