"""Tuning of the online estimator and its flat ``params`` vector.

:class:`OnlineTuning` holds the estimator's knobs with the reasons for their
defaults; :func:`step_parameters` packs calibration, noise, saturation and
tuning into the ``params`` vector of ``skyscale_online_step`` (layout
``PARAM_BLOCKS`` in :mod:`estimator.online.layout`), the same vector an FMU
of the step function takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from dynamics.exceptions import InvalidInput

from ..motion import MOTION_THRESHOLD
from ..payload_model import calibration_list
from ..segments import REST_SPEED, SHAKING
from .layout import param_layout

#: A calibration's Stribeck fields, packed as they are.
_STRIBECK = ("stribeck", "stribeck_speed", "stribeck_exponent")


@dataclass(frozen=True)
class OnlineTuning:
    """Tuning of the online estimator; every default says why it is what it is.

    Attributes:
        process_noise_mass: Random-walk density of m [kg/√s]: the load may
            drift by ~1 g/s (spilling, a cable's slack) between grasps; real
            grasps and releases are left to the change detector.
        process_noise_moment: Of m·c [kg·m/√s]: a 0.3 kg object slipping
            1 mm/s in the gripper.
        gate_sigma: Innovation gate, as the two-sided normal tail it matches
            [σ]: 3σ ↔ χ²(nq) at 0.9973 (11.83 for two joints), as PX4.
        cusum_drift: CUSUM drift k [σ]: with k = 1.5 and h = 8 the mean run
            to a false alarm is ~10¹¹ samples for N(0, 1) innovations
            (Siegmund's approximation), years at 50 Hz.
        cusum_threshold: CUSUM threshold h [σ]: above 2 (clip − k) = 7, so
            one or two outliers in a row never fire it, and below
            3 (clip − k) = 10.5: a change, gated at first, fires on its third
            sample (40 ms after it at 50 Hz).
        cusum_clip: Bound on each normalised mass innovation z [σ]
            (Huber-like), so that one spike cannot fire the detector alone.
        reject_reset: Consecutive gated samples that force a covariance reset
            [samples]: PX4's bump for a change the mass test misses (the
            object slipping in the gripper). Five 3σ rejections in a row by
            chance: 0.0027⁵ ≈ 1e-13; at 50 Hz the reset comes after 0.1 s.
        valid_std: Mass std below which a sample counts as good [kg]: 20 g
            tells the paper's smallest usable 50 g from nothing at 2.5σ.
        settled_std: Mass std that means settled [kg] (smaller).
        valid_count: Consecutive good samples to become valid.
        invalid_count: Consecutive bad samples to lose validity.
        identifiable_ratio: A component is determined when its variance has
            fallen below this fraction of the prior's (std ten times smaller).
        com_min_mass: Below this mass [kg] (or 3σ of it) c = m·c/m is NaN.
        friction_decorrelation: Joint motion [rad] after which a servo's
            stuck friction is a new, independent draw (the filter's C ← 0).
            Default :data:`~estimator.motion.MOTION_THRESHOLD`, the travel
            that counts as a motion: a joint that has moved that far has
            slipped, and where it sticks again its gear holds whatever the
            new pose needs, so the friction re-seats exactly where the
            direction term sees a motion, including a joint's creep into its
            pose after a grasp. An encoder flickering by a tick at rest stays
            one draw. The batch fit's friction segments use the same travel
            (:func:`~estimator.segments.friction_segments`).
        motion_threshold: How far [rad] a joint must move from where its
            last motion direction was set to count as a new motion, setting
            d = sign(q − q_last) (the direction term d·coulomb, see
            :mod:`estimator.online.step`). Default
            :data:`~estimator.motion.MOTION_THRESHOLD` (why that travel: its
            docs). Motion accumulates (a Schmitt trigger), so a slow creep is
            seen once it has gone that far.
        rest_speed: A joint turning faster than this [rad/s] is moving: its
            kinematics enter per sample, not held at their mean since it last
            moved, and its friction opposes its velocity
            (:mod:`estimator.online.step`). Default: the batch fit's and the
            calibration's fixed :data:`~estimator.segments.REST_SPEED` (why
            it is 0.1 rad/s is said there); a move slower than it is seen
            once it travels past ``motion_threshold``, which restarts the
            mean too.
        shaking_acceleration, shaking_rate: A UAV accelerating faster than
            this [m/s²] (the IMU's linear acceleration, gravity excluded) or
            turning faster than this [rad/s] shakes the arm enough to re-seat
            its gears at every sample: each such sample is a friction draw
            of its own (and the sample after it a new one), and a joint that
            does not slide has no direction term and coulomb² in the band,
            as in the batch fit, which uses these defaults
            (:data:`~estimator.segments.SHAKING`).
        prior: π4 before any sample: (m [kg], m·cx, m·cy, m·cz [kg·m]).
        prior_std: Its std: 0.5 kg covers the paper's arm's 0.45 kg limit;
            0.05 kg·m a 0.45 kg load 11 cm off the tool frame.
    """

    process_noise_mass: float = 1e-3
    process_noise_moment: float = 3e-4
    gate_sigma: float = 3.0
    cusum_drift: float = 1.5
    cusum_threshold: float = 8.0
    cusum_clip: float = 5.0
    reject_reset: int = 5
    valid_std: float = 0.02
    settled_std: float = 0.005
    valid_count: int = 5
    invalid_count: int = 3
    identifiable_ratio: float = 0.01
    com_min_mass: float = 0.02
    friction_decorrelation: float = MOTION_THRESHOLD  # as the batch's segments
    motion_threshold: float = MOTION_THRESHOLD  # as Recording.last_motion
    rest_speed: float = REST_SPEED
    shaking_acceleration: float = SHAKING[0]
    shaking_rate: float = SHAKING[1]
    prior: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    prior_std: tuple[float, float, float, float] = (0.5, 0.05, 0.05, 0.05)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = np.asarray(getattr(self, f.name), dtype=float)
            if not np.isfinite(value).all() or value.size != (
                4 if "prior" in f.name else 1
            ):
                raise InvalidInput(
                    f.name, getattr(self, f.name), "bad size or not finite"
                )
            if f.name != "prior" and (value <= 0).any():
                raise InvalidInput(f.name, getattr(self, f.name), "must be > 0")


#: The online estimator's white noise where neither the caller nor the
#: calibration gives one [N·m].
DEFAULT_NOISE_STD = 0.01


def default_noise(arm, calibration, noise_std) -> np.ndarray:
    """Each joint's noise σ [N·m]: ``noise_std`` if given, else its
    calibration's ``noise_std``, else :data:`DEFAULT_NOISE_STD`."""
    if noise_std is not None:
        return np.broadcast_to(np.asarray(noise_std, dtype=float), (arm.nq,))
    cal = calibration_list(arm, calibration)
    return np.array(
        [DEFAULT_NOISE_STD if c.noise_std is None else c.noise_std for c in cal]
    )


def step_parameters(
    arm, calibration=None, noise_std=None, saturation=None, tuning=None, com=None
):
    """The flat ``params`` vector of ``skyscale_online_step`` (``PARAM_BLOCKS``).

    Args:
        arm: The :class:`~dynamics.ArmModel` (joint names and order).
        calibration: Joint name → :class:`ServoCalibration` (or a
            :class:`CalibrationResult`); missing joints get the identity
            (gain 1, offset 0, friction 0, direction +1, coulomb 0, damping
            0). Its ``coulomb`` is the direction term's friction,
            ``friction`` the residual band of the consider bias, ``damping``
            the motor's back-EMF, ``load_friction`` the friction's growth
            with the load torque.
        noise_std: White torque noise σ, scalar or (nq,) [N·m], > 0; None:
            :func:`default_noise` (the calibration's). The calibration's
            friction band is a separate, considered bias.
        saturation: (nq,) reading limits [N·m], or None for +inf (no check).
        tuning: An :class:`OnlineTuning`; None for the defaults.
        com: The known centre of mass (3,) [m, tool frame], or None
            (estimated).

    Raises:
        InvalidInput: An unknown joint, a non-positive σ or limit, a ``com``
            that is not three finite numbers.
    """
    nq, lay = arm.nq, param_layout(arm.nq)
    tuning = OnlineTuning() if tuning is None else tuning
    cal = calibration_list(arm, calibration)
    params = np.zeros(lay.size)
    keys = ("gain", "offset", "friction", "direction", "coulomb", "damping")
    for key in (*keys, "load_friction", *_STRIBECK):
        params[getattr(lay, key)] = [getattr(c, key) for c in cal]
    params[lay.hold] = [c.rest_term for c in cal]
    sigma = default_noise(arm, calibration, noise_std)
    if not (np.isfinite(sigma) & (sigma > 0)).all():
        raise InvalidInput("noise_std", noise_std, f"needs {nq} values > 0 [N·m]")
    limit = np.full(nq, np.inf) if saturation is None else np.asarray(saturation, float)
    if limit.shape != (nq,) or not (limit > 0).all():
        raise InvalidInput("saturation", saturation, f"needs {nq} limits > 0 [N·m]")
    params[lay.noise_std], params[lay.saturation] = sigma, limit
    for f in fields(tuning):
        if f.name != "gate_sigma":
            params[getattr(lay, f.name)] = getattr(tuning, f.name)
    probability = math.erf(tuning.gate_sigma / math.sqrt(2.0))
    params[lay.gate] = chi2_quantile(nq, probability)
    if com is not None:
        try:
            c0 = np.array(com, dtype=float).reshape(3)
        except (TypeError, ValueError) as exc:
            raise InvalidInput("com", com, "needs 3 numbers [m, tool frame]") from exc
        if not np.isfinite(c0).all():
            raise InvalidInput("com", com, "needs 3 finite numbers [m, tool frame]")
        params[lay.com_known], params[lay.known_com] = 1.0, c0
    return params


def chi2_quantile(dof: int, probability: float) -> float:
    """χ² quantile for integer ``dof`` (closed-form survival function, bisection).

    Pure Python so that scipy stays optional: for even k the survival function
    is e^(−x/2) Σ_{i<k/2} (x/2)^i / i!, for odd k it is erfc(√(x/2)) plus
    e^(−x/2) Σ_{i=1}^{(k−1)/2} (x/2)^(i−1/2) / Γ(i+1/2). E.g. k = 2,
    p = 0.9973 (3σ): −2 ln(0.0027) = 11.83.
    """
    if dof < 1 or not 0.0 < probability < 1.0:
        raise ValueError(
            f"need dof ≥ 1 and 0 < probability < 1, got {dof}, {probability}"
        )

    def survival(x: float) -> float:
        h = x / 2.0
        if dof % 2 == 0:
            return math.exp(-h) * sum(h**i / math.factorial(i) for i in range(dof // 2))
        odd = sum(h ** (i - 0.5) / math.gamma(i + 0.5) for i in range(1, dof // 2 + 1))
        return math.erfc(math.sqrt(h)) + math.exp(-h) * odd

    low, high = 0.0, 10.0 * dof + 100.0
    for _ in range(200):  # bisection to machine precision
        mid = 0.5 * (low + high)
        low, high = (mid, high) if survival(mid) > 1.0 - probability else (low, mid)
    return 0.5 * (low + high)
