"""The sign of each joint's last motion, a Schmitt trigger on its angle.

A servo's gear friction holds against the way its joint last moved (lifted
into a pose it reads high, sagged into it low): the estimators' direction
term needs that way, per joint and sample. :attr:`Recording.last_motion`
holds it, computed here; the online estimator runs the same trigger in its
step function.
"""

from __future__ import annotations

import numpy as np

#: How far a joint must move from where its last motion was seen to count as
#: a new motion [rad]: more than one AX-18A tick (0.005 rad) and about four
#: MX-28 ticks (3.9 of 1.5 mrad), so an encoder flickering by a tick at rest
#: is no motion, while any real move into a pose is (the online estimator's
#: ``motion_threshold`` and ``friction_decorrelation`` default to it).
MOTION_THRESHOLD = 0.006


def motion_direction(q: np.ndarray) -> np.ndarray:
    """Sign of each joint's last motion up to each sample (N, nq): −1, 0, +1.

    0 until a joint has moved. A motion is a travel of more than
    :data:`MOTION_THRESHOLD` from where the last one was seen (a Schmitt
    trigger). The gear friction of a joint that came to rest keeps acting
    against this last motion (``ServoCalibration.load_torque``).
    """
    motion = np.zeros_like(q)
    if not len(q):
        return motion
    ref, d = q[0].copy(), np.zeros(q.shape[1])
    for k in range(len(q)):
        step = q[k] - ref
        moved = np.abs(step) > MOTION_THRESHOLD
        d = np.where(moved, np.sign(step), d)
        ref = np.where(moved, q[k], ref)
        motion[k] = d
    return motion
