"""Static segments, and least squares with friction held per segment.

A servo's gear friction stays put while its joint holds still and re-seats
when it moves: samples are cut into segments over which it is constant
(:func:`static_segments`, :func:`friction_segments`), and the fits treat it
as a bias shared within a segment (:func:`gls_normal_equations`). Within a
segment, rest windows (:func:`rest_windows`) are where the arm model can be
held at its mean.
"""

from __future__ import annotations

import numpy as np

from dynamics.base_motion import ANGULAR_VELOCITY, LINEAR_ACCELERATION

from .motion import MOTION_THRESHOLD

#: Joint speed [rad/s] above which a joint is moving (sliding), not at rest:
#: an AX-18A hunting around its goal buzzes across a tick edge and its
#: Present Speed reads up to six or seven steps of 0.0116 rad/s, which is
#: still rest (the simulated paper servos at rest: ten steps in 0.2 % of the
#: samples at POS(0, 90), which then count as a move; an MX-28 one step).
REST_SPEED = 0.1

#: How far apart two poses may be and still be one pose [rad], for grouping
#: poses (:func:`pose_groups`, the calibration's cross-validation): a few
#: encoder ticks (an AX-18A's tick is 0.005 rad), so that a servo hunting
#: around its goal, or sagging into it, stays one pose, while a move of the
#: arm starts another. The friction re-seats at a smaller travel
#: (:data:`~estimator.motion.MOTION_THRESHOLD`, :func:`static_segments`).
POSE_RESOLUTION = 0.02


def static_segments(q: np.ndarray, *keys: np.ndarray) -> np.ndarray:
    """A label per sample (N,): a new one whenever a joint moves.

    Samples are taken in order; a segment ends when any joint is more than
    :data:`~estimator.motion.MOTION_THRESHOLD` [rad] from where the segment
    began (the travel that counts as a motion: over a segment a servo's gear
    friction stays put), or any of ``keys`` (e.g. the known load, the run)
    changes.
    """
    labels = np.zeros(len(q), dtype=int)
    start = 0
    for k in range(1, len(q)):
        moved = np.abs(q[k] - q[start]).max() > MOTION_THRESHOLD
        if moved or any(key[k] != key[k - 1] for key in keys):
            start = k
            labels[k] = labels[k - 1] + 1
        else:
            labels[k] = labels[k - 1]
    return labels


#: Base acceleration [m/s²] and angular velocity [rad/s] beyond which the
#: UAV shakes the arm enough to re-seat its gears at every sample.
SHAKING = (0.2, 0.05)


def shaking_samples(recording) -> np.ndarray:
    """Samples at which the UAV shakes the arm's gears loose (N,) bool.

    Its IMU reads a linear acceleration above :data:`SHAKING` [0] [m/s²] or
    an angular velocity above :data:`SHAKING` [1] [rad/s]. All False without
    ``recording.base`` (hover).
    """
    if recording.base is None:
        return np.zeros(len(recording), dtype=bool)
    base = np.asarray(recording.base)
    return (np.linalg.norm(base[:, LINEAR_ACCELERATION], axis=1) > SHAKING[0]) | (
        np.linalg.norm(base[:, ANGULAR_VELOCITY], axis=1) > SHAKING[1]
    )


def friction_side(recording) -> tuple[np.ndarray, np.ndarray]:
    """The side each joint's Coulomb friction acts on, per sample.

    Returns ``(d, unknown)``, both (N, nq): the sign d of the motion the
    friction opposes (the direction term's, −1, 0, +1) and where its side is
    not known. A joint turning faster than :data:`REST_SPEED` slides: d is
    the sign of its velocity. One at rest keeps the friction of its last
    motion (``recording.last_motion``), but not where the UAV shakes
    (:func:`shaking_samples`): that re-seats the gears, and the side is
    unknown (d = 0).
    """
    d = np.asarray(recording.last_motion, dtype=float)
    shaking = shaking_samples(recording)[:, None]
    sliding = np.zeros(d.shape, dtype=bool)
    if recording.v is not None:
        v = np.asarray(recording.v, dtype=float)
        sliding = np.abs(v) > REST_SPEED
        d = np.where(sliding, np.sign(v), d)
    unknown = shaking & ~sliding
    return np.where(unknown, 0.0, d), unknown


def friction_segments(recording) -> np.ndarray:
    """Segments over which a servo's friction stays put (N,) labels.

    The arm holding a pose on a still UAV keeps its friction: a segment ends
    where a joint has moved more than :data:`~estimator.motion.MOTION_THRESHOLD`
    from where it began (:func:`static_segments` at that resolution: a joint
    that moved slipped, and re-seats where it sticks again; the travel the
    direction term counts as a motion, the online filter's re-draw). A
    servo hunting by a tick around its goal stays one segment; one hunting
    across three ticks (two from where the segment began: 10 mrad on an
    AX-18A) re-seats by this rule, its friction then counted as several
    draws where it may be one (the simulated servos hunt across two). A
    shaking UAV re-seats the gears all the time (the dither that lets slow
    up-and-down motion average friction out): every such sample
    (:func:`shaking_samples`) is a segment of its own, and the still samples
    after it start a new one (their travel counted from the last shaking
    sample's angles, where the online filter sets its reference too).
    """
    shaking = shaking_samples(recording)
    q = np.asarray(recording.q)
    if not shaking.any():
        return static_segments(q)
    # still samples after shaking start a segment: the gears re-seated
    labels = static_segments(q, np.cumsum(shaking))
    out = labels.copy()
    out[shaking] = labels.max() + 1 + np.arange(int(shaking.sum()))
    # numbered in order of appearance, as static_segments numbers them
    _, first, inverse = np.unique(out, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inverse.reshape(-1)]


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


def within_variance(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Variance of ``values`` (N, nq) about their segment's mean, per column.

    One mean per segment is spent: the sum of squares is divided by N − G
    (at least 1). Units: those of ``values``, squared.
    """
    within = values - segment_means(values, labels)
    dof = max(len(values) - (int(labels.max()) + 1 if len(labels) else 0), 1)
    return np.sum(within**2, axis=0) / dof


def gls_chi2(residual, weights, white, held, labels) -> float:
    """``rᵀ Σ⁻¹ r`` under the model of :func:`gls_normal_equations` (same args)."""
    r = residual * np.sqrt(weights)
    n = np.bincount(labels).astype(float)[:, None]
    mean = segment_rows(r, labels)
    within = np.sum((r - mean[labels]) ** 2 / white[None, :])
    between = np.sum(n * mean**2 / (white[None, :] + n * held))
    return float(within + between)


def gls_normal_equations(design, target, weights, white, held, labels):
    """Normal equations of least squares with a bias held per segment.

    Per joint j the residuals of one segment g share a bias of variance
    ``held_gj`` (friction stuck somewhere in its band) on top of white noise
    of variance ``white_j``: covariance ``white·1 + held·11ᵀ``.
    Its inverse splits each segment into the scatter around the segment's
    mean (weight 1/white) and the mean itself (weight n/(white + n·held)),
    so nothing here cancels numerically.

    Args:
        design: (N, nq, p) rows. target: (N, nq). weights: (N, nq) per-sample
            multipliers (robust loss). white: (nq,) [N²·m²]. held: (nq,)
            or per segment (G, nq) [N²·m²].
        labels: (N,) segment of each sample (:func:`friction_segments`).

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
    seg_weight = n / (white[None, :] + n * held)  # (G, nq)
    hess += np.einsum("gjp,gj,gjl->pl", seg_rows, seg_weight, seg_rows)
    grad += np.einsum("gjp,gj,gj->p", seg_rows, seg_weight, seg_values)
    return hess, grad


def rest_windows(q: np.ndarray, v: np.ndarray | None, labels: np.ndarray) -> np.ndarray:
    """Sub-segments of ``labels`` over which the arm is at rest (N,) labels.

    A window ends where any joint has travelled more than
    :data:`~estimator.motion.MOTION_THRESHOLD` from where it began (more
    than one tick's flicker) or where a joint turns faster than
    :data:`REST_SPEED` (a new window starts there, as the online filter's
    held mean restarts), and with every segment of ``labels``. Within a
    window the arm's model can be held at its mean (:func:`segment_means`):
    what varies there is encoder flicker, not motion.
    """
    q = np.asarray(q, dtype=float)
    if v is None:
        fast = np.zeros(len(q), dtype=bool)
    else:
        fast = (np.abs(np.asarray(v, dtype=float)) > REST_SPEED).any(axis=1)
    # a fast sample changes the key: a new window starts there
    return static_segments(q, labels, np.cumsum(fast))
