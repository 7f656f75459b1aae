"""Flat vectors of ``skyscale_online_step``: layouts, event bits, χ² gate.

The online step function (:mod:`estimator.online.step`) takes and returns
flat vectors so that it can become an FMU. Their layouts are tables below:
each block has a name, a size (``"nq"``: one entry per joint, in the arm's
joint order; ``"4·nq"``: four per joint) and a meaning with its unit.
:class:`Layout` turns a table into named indices: for ``st =
state_layout(nq)``, ``st.pi`` is ``slice(0, 4)``, ``st.t_last`` the int 22.
The state's per-joint blocks come last, so that every scalar's index is the
same for any number of joints.
"""

from __future__ import annotations

import numpy as np

from dynamics.base_motion import BASE_SIZE

#: Event bits of ``output[OUTPUT.events]`` and their names in
#: :attr:`PayloadEstimate.events`. The first five flag the sample as bad
#: input: the state is left as it was but for ``n_flagged``.
#:
#: ======  ============  ======================================================
#: bit     name          meaning
#: ======  ============  ======================================================
#: 1       nonfinite     NaN or ±inf in t, q, tau, v, a or base
#: 2       time          t not after the last processed sample (back/repeat)
#: 4       saturated     a reading with abs(reading) ≥ its saturation limit
#: 8       quaternion    base quaternion (x, y, z, w) norm off 1 by > 1e-3
#: 16      malformed     Python only: wrong length or type, never fed in
#: 32      gated         test ratio > 1: sample rejected, π4 untouched
#: 64      change        covariance reset to the prior (a change detected)
#: 128     grasp         the change was the upward CUSUM (mass rose)
#: 256     release       the change was the downward CUSUM (mass fell)
#: ======  ============  ======================================================
EVENT_NONFINITE = 1
EVENT_TIME = 2
EVENT_SATURATED = 4
EVENT_QUATERNION = 8
EVENT_MALFORMED = 16
EVENT_GATED = 32
EVENT_CHANGE = 64
EVENT_GRASP = 128
EVENT_RELEASE = 256
EVENT_NAMES = {
    EVENT_NONFINITE: "nonfinite",
    EVENT_TIME: "time",
    EVENT_SATURATED: "saturated",
    EVENT_QUATERNION: "quaternion",
    EVENT_MALFORMED: "malformed",
    EVENT_GATED: "gated",
    EVENT_CHANGE: "change",
    EVENT_GRASP: "grasp",
    EVENT_RELEASE: "release",
}


def event_names(bits: int) -> tuple[str, ...]:
    """Names of the events set in a bitmask, in bit order."""
    return tuple(name for bit, name in EVENT_NAMES.items() if bits & bit)


def _size(size, nq: int) -> int:
    """A block's size: an int as it is, ``"nq"`` → nq, ``"k·nq"`` → k·nq."""
    if isinstance(size, str):
        return int(size.removesuffix("nq").rstrip("·") or 1) * nq
    return size


class Layout:
    """Named blocks of a flat vector, laid out one after another.

    Each block becomes an attribute: an int for a scalar block (declared
    size 1), a slice otherwise, per-joint blocks included however many joints
    there are (a one-joint arm's ``q`` is ``slice(k, k + 1)``, so values
    written there keep their shape); ``size`` is the vector's length,
    ``blocks`` the table and ``spans`` block name → (start, size). A size is
    an int, ``"nq"`` or ``"k·nq"`` (k entries per joint).
    """

    def __init__(self, name: str, blocks, nq: int = 0) -> None:
        self.name = name
        declared = tuple(blocks)
        self.blocks = tuple((b, _size(s, nq), doc) for b, s, doc in declared)
        self.spans: dict[str, tuple[int, int]] = {}
        at = 0
        for (block, size, _), (_, kind, _) in zip(self.blocks, declared, strict=True):
            scalar = kind == 1  # an int 1, not a per-joint block of one joint
            setattr(self, block, at if scalar else slice(at, at + size))
            self.spans[block] = (at, size)
            at += size
        self.size = at

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, size={self.size})"


#: ``state``: everything the filter carries from one sample to the next.
STATE_BLOCKS = (
    ("pi", 4, "π4 = m [kg], m·cx, m·cy, m·cz [kg·m] (tool frame)"),
    ("covariance", 16, "P, covariance of π4, 4×4 row-major"),
    ("cusum_up", 1, "upward CUSUM statistic [σ]"),
    ("cusum_down", 1, "downward CUSUM statistic [σ]"),
    ("t_last", 1, "time of the last processed sample [s]"),
    ("started", 1, "1 once a sample has been processed"),
    ("n_accepted", 1, "samples used"),
    ("n_rejected", 1, "samples gated (test ratio > 1)"),
    ("n_flagged", 1, "samples flagged as bad input"),
    ("n_changes", 1, "changes detected (covariance resets)"),
    ("good_run", 1, "consecutive good samples (valid hysteresis)"),
    ("bad_run", 1, "consecutive bad samples (valid hysteresis)"),
    ("reject_run", 1, "consecutive gated samples"),
    ("valid", 1, "valid flag (0/1)"),
    ("settled", 1, "settled flag (0/1)"),
    ("t_change", 1, "time of the last change [s], NaN before one"),
    ("residual_rms", 1, "RMS of y − H π4 after the last processed sample [N·m]"),
    ("draw_samples", 1, "accepted samples since the bias's re-draw or a change"),
    (
        "cross_covariance",
        "4·nq",
        "C = Cov(π4, b), b the friction bias, 4×nq row-major [kg·N·m; kg·m·N·m]",
    ),
    ("q_ref", "nq", "joint angles where the current friction bias was drawn [rad]"),
    ("draw_torque", "nq", "mean payload torque y over those samples [N·m]"),
    ("draw_regressor", "4·nq", "mean H over them, nq×4 row-major [m²/s², m/s²]"),
    ("q_last", "nq", "joint angles where each joint's last motion was seen [rad]"),
    (
        "last_motion",
        "nq",
        "d, sign of each joint's last motion (−1, 0, +1; 0 before any) [-]",
    ),
    (
        "rest_kinematics",
        "3·nq",
        "mean q [rad], v [rad/s], a [rad/s²] of each joint since its mean "
        "restarted (q: a motion; all three: turning fast or a re-draw)",
    ),
    ("rest_samples", "3·nq", "samples in each entry's rest_kinematics mean"),
)

#: ``output``: the estimate after the step. θ = (m, cx, cy, cz), c = m·c/m.
OUTPUT_BLOCKS = (
    ("theta", 4, "m [kg], cx, cy, cz [m] (tool frame); NaN if not identifiable"),
    ("std", 4, "standard deviations of θ [kg, m]; NaN if not identifiable"),
    ("valid", 1, "valid (0/1)"),
    ("settled", 1, "settled (0/1)"),
    ("test_ratio", 1, "NIS / gate of this sample; NaN if flagged"),
    ("events", 1, "event bitmask of this sample (EVENT_*)"),
    ("n_accepted", 1, "samples used"),
    ("n_rejected", 1, "samples gated"),
    ("n_flagged", 1, "samples flagged as bad input"),
    ("n_changes", 1, "changes detected"),
    ("identifiable", 4, "1 where m, cx, cy, cz are determined"),
    ("nis", 1, "normalised innovation squared; NaN if flagged"),
    ("t", 1, "time of the estimate (last processed sample) [s]"),
    ("t_change", 1, "time of the last change [s], NaN before one"),
    ("residual_rms", 1, "RMS torque residual of the last processed sample [N·m]"),
    ("z", 1, "normalised mass innovation fed to the CUSUM [σ]; NaN if flagged"),
    ("covariance", 16, "covariance of θ, 4×4 row-major; NaN rows where unknown"),
)

#: ``input``: one sample.
INPUT_BLOCKS = (
    ("t", 1, "time [s]"),
    ("q", "nq", "joint angles [rad]"),
    ("tau", "nq", "servo torque readings [N·m], servo sense, uncalibrated"),
    ("v", "nq", "joint velocities [rad/s]"),
    ("a", "nq", "joint accelerations [rad/s²]"),
    ("base", BASE_SIZE, "BaseMotion.as_vector(): quaternion x, y, z, w, ω, α, a"),
)

#: ``params``: calibration, noise and tuning (see :class:`OnlineTuning`).
PARAM_BLOCKS = (
    ("gain", "nq", "calibration gain [-]"),
    ("offset", "nq", "calibration offset [N·m]"),
    ("friction", "nq", "residual friction band half-width (consider bias) [N·m]"),
    ("coulomb", "nq", "Coulomb friction along the last motion, d·coulomb [N·m]"),
    ("direction", "nq", "servo sense vs URDF axis (±1)"),
    ("noise_std", "nq", "torque noise σ [N·m]"),
    ("saturation", "nq", "abs(reading) at which it is saturated [N·m] (inf: none)"),
    ("process_noise_mass", 1, "random-walk density of m [kg/√s]"),
    ("process_noise_moment", 1, "random-walk density of m·c [kg·m/√s]"),
    ("gate", 1, "χ²(nq) gate on NIS"),
    ("cusum_drift", 1, "CUSUM drift [σ]"),
    ("cusum_threshold", 1, "CUSUM threshold [σ]"),
    ("cusum_clip", 1, "bound on each CUSUM increment's z [σ]"),
    ("reject_reset", 1, "consecutive gated samples forcing a reset"),
    ("valid_std", 1, "mass std below which a sample is good [kg]"),
    ("settled_std", 1, "mass std that means settled [kg]"),
    ("valid_count", 1, "good samples in a row to become valid"),
    ("invalid_count", 1, "bad samples in a row to lose validity"),
    ("identifiable_ratio", 1, "variance / prior variance below which determined"),
    ("com_min_mass", 1, "mass below which c is NaN [kg]"),
    ("friction_decorrelation", 1, "joint motion re-drawing the friction bias [rad]"),
    ("motion_threshold", 1, "travel |q − q_last| that counts as a motion [rad]"),
    ("prior", 4, "π4 before any sample [kg, kg·m ×3]"),
    ("prior_std", 4, "std of the prior, also the reset covariance's [kg, kg·m ×3]"),
    # appended after the first landed layout (issue 3): its indices stand
    ("damping", "nq", "motor back-EMF: torque lost per joint speed [N·m·s/rad]"),
    ("rest_speed", 1, "joint speed above which it slides, kinematics unheld [rad/s]"),
    # appended after issue 4's first layout
    ("shaking_acceleration", 1, "base acceleration that shakes the gears [m/s²]"),
    ("shaking_rate", 1, "base angular velocity that shakes the gears [rad/s]"),
    # appended for the known centre of mass (issue 11)
    ("com_known", 1, "1: the centre of mass is known_com, only m is estimated"),
    ("known_com", 3, "the known centre of mass [m, tool frame] (if com_known)"),
    # appended for the load-dependent friction (issue 12)
    ("load_friction", "nq", "friction growth with the load torque, d·L·|τ| [-]"),
    ("hold", "nq", "direction term of a joint at rest, d·hold, signed [N·m]"),
    ("stribeck", "nq", "Stribeck friction of a sliding joint [N·m]"),
    ("stribeck_speed", "nq", "speed where the Stribeck term is 1/e of it [rad/s]"),
    ("stribeck_exponent", "nq", "how sharply the Stribeck term falls [-]"),
)

OUTPUT = Layout("output", OUTPUT_BLOCKS)


def state_layout(nq: int) -> Layout:
    """Layout of ``state`` for an arm of nq joints (size 18·nq + 36)."""
    return Layout("state", STATE_BLOCKS, nq)


def input_layout(nq: int) -> Layout:
    """Layout of ``input`` for an arm of nq joints (size 1 + 4·nq + 13)."""
    return Layout("input", INPUT_BLOCKS, nq)


def param_layout(nq: int) -> Layout:
    """Layout of ``params`` for an arm of nq joints (size 8·nq + 30)."""
    return Layout("params", PARAM_BLOCKS, nq)


def initial_state(params, nq: int) -> np.ndarray:
    """The state before any sample: π4 = prior, P = diag(prior_std²), C = 0.

    ``q_ref`` and ``q_last`` are 0 until the first sample sets them
    (``started`` = 0 tells); ``last_motion`` is 0 (no motion seen yet, no
    direction term) until a later sample moves a joint.
    """
    lay, st = param_layout(nq), state_layout(nq)
    params = np.asarray(params, dtype=float).reshape(-1)
    state = np.zeros(st.size)
    state[st.pi] = params[lay.prior]
    state[st.covariance] = np.diag(params[lay.prior_std] ** 2).reshape(-1)
    state[st.t_change] = state[st.residual_rms] = np.nan
    return state
