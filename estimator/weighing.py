"""An active weighing manoeuvre: :func:`plan_weighing` and :class:`WeighingPlan`.

Held still, a Dynamixel reads a payload through a staircase of duty steps
and a gear that sticks anywhere in its friction band: payloads 20 g apart
can read the same (issue 4). Moving, the servo sweeps its steps, its
friction shows from both sides, and the payload's inertia and centre of
mass enter the torques. The plan is a short goal-position trajectory
around the held pose ``q0`` chosen to make that motion informative:

* the family: per joint ``q_j(t) = q0_j + A_j · sin²(π t / T) · (sin(2π n_j
  t / T + φ_j) + s_j)`` over the manoeuvre's length T, s_j = 0 about the
  pose, or ±1 all to one side for a joint its limit leaves too little
  room. The sin² envelope starts and ends at the pose with zero speed and
  acceleration; n_j whole cycles
  (1–3) and the phase φ_j (0 or ¼ cycle) set how the joints move against
  each other; the amplitude A_j is the bound or half of it, each within
  the joint's limits;
* the criterion: D-optimal. Each candidate's samples give the regression
  of the estimators, ``τ = Y π4 + d·c + o`` per joint, π4 = (m, m·c) the
  payload's parameters, c a Coulomb friction on the side d of the motion,
  o an offset; the log-determinant of π4's information with the
  friction and offsets marginalised (a Schur complement) is the score:
  friction that flips with the motion must not pass for mass. π4's
  components that no candidate reaches (a centre of mass along the joint
  axes of a planar arm) are left out of the determinant;
* the limits: the joints' limits, a speed bound (``max_speed``), and, given
  the servos, their torque: the candidate's torque with ``max_mass`` held
  stays within ``torque_share`` of each servo's stall torque.

What it costs: T seconds (default 2 s) off the task, and the motion
``path_length`` [rad] of the plan. The evaluation of 144 candidates on the
paper's arm takes about a second (the regressor per sample).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics import ArmModel, InvalidInput, Payload
from dynamics.servo import servo_spec

#: Whole cycles per joint and phases [cycles] the family holds.
CYCLES = (1, 2, 3)
PHASES = (0.0, 0.25)
#: Amplitudes tried, as shares of the bound.
AMPLITUDE_SHARES = (0.5, 1.0)


@dataclass(frozen=True)
class WeighingPlan:
    """A goal-position trajectory for weighing, from its start.

    Attributes:
        t: Times [s] from the manoeuvre's start, 0 … duration (N,).
        q_goal: Goal joint angles [rad] (N, nq), at the pose at both ends.
        q0: The held pose [rad] (nq,).
        amplitude: Each joint's A_j [rad]; cycles: n_j; phase: φ_j [cycles];
            centre: s_j, the excursion's side (0: about the pose; −1 below
            it, +1 above it, for a joint near a limit).
        information: The D-criterion, log det of π4's marginal information
            over the components the plan determines [-].
        determined: Which of (m, m·cx, m·cy, m·cz) it determines.
        max_speed: The plan's largest speed per joint [rad/s].
        path_length: Its summed joint travel [rad].
    """

    t: np.ndarray
    q_goal: np.ndarray
    q0: np.ndarray
    amplitude: np.ndarray
    cycles: np.ndarray
    phase: np.ndarray
    centre: np.ndarray
    information: float
    determined: np.ndarray
    max_speed: np.ndarray
    path_length: float

    @property
    def duration(self) -> float:
        """The manoeuvre's length [s]."""
        return float(self.t[-1])

    def goal(self, t: float) -> np.ndarray:
        """The goal [rad] at ``t`` [s] from the start (the pose outside)."""
        if not 0.0 < t < self.duration:
            return self.q0.copy()
        return _trajectory(
            np.array([t]),
            self.duration,
            self.q0,
            self.amplitude,
            self.cycles,
            self.phase,
            self.centre,
        )[0][0]


def _trajectory(t, duration, q0, amplitude, cycles, phase, centre):
    """q, v, a of the family (module doc) at times t: each (N, nq)."""
    w = np.pi / duration
    env = np.sin(w * t) ** 2
    d_env = w * np.sin(2 * w * t)
    dd_env = 2 * w**2 * np.cos(2 * w * t)
    k = 2 * np.pi * cycles / duration  # (nq,)
    arg = k * t[:, None] + 2 * np.pi * phase
    s, c = np.sin(arg) + centre, np.cos(arg)
    q = q0 + amplitude * env[:, None] * s
    v = amplitude * (d_env[:, None] * s + env[:, None] * k * c)
    a = amplitude * (
        dd_env[:, None] * s
        + 2 * d_env[:, None] * k * c
        - env[:, None] * k**2 * (s - centre)
    )
    return q, v, a


def _information(arm, q, v, a, noise) -> np.ndarray:
    """π4's information [1/kg², …] with each joint's friction side and offset
    marginalised (module doc)."""
    nq = arm.nq
    side = np.sign(v)
    blocks = []
    for k in range(len(q)):
        y = arm.payload_regressor(q[k], v[k], a[k])[:, :4]
        nuisance = np.hstack([np.diag(side[k]), np.eye(nq)])
        blocks.append(np.hstack([y, nuisance]) / noise[:, None])
    g = np.vstack(blocks)
    info = g.T @ g
    a_pp, a_pn, a_nn = info[:4, :4], info[:4, 4:], info[4:, 4:]
    return a_pp - a_pn @ np.linalg.pinv(a_nn) @ a_pn.T


def plan_weighing(
    arm: ArmModel,
    q0: Sequence[float],
    calibration=None,
    *,
    duration: float = 2.0,
    max_amplitude: float = 0.2,
    max_speed: float = 2.0,
    servos: Sequence[str] | None = None,
    max_mass: float = 0.5,
    torque_share: float = 0.8,
    rate: float = 50.0,
) -> WeighingPlan:
    """The most informative manoeuvre of the family around ``q0`` (module doc).

    Args:
        arm: The arm model.
        q0: The held pose [rad] (nq,), within the joint limits.
        calibration: Joint name → ServoCalibration (or a CalibrationResult):
            its ``noise_std`` weighs the joints (None: equal).
        duration: The manoeuvre's length T [s], > 0.
        max_amplitude: The bound on each joint's excursion from ``q0``
            [rad], > 0.
        max_speed: The bound on each joint's speed [rad/s], > 0.
        servos: The joints' servos (names, any case): their torque bounds
            the plan (``torque_share`` of the stall torque at 12 V, or the
            rated voltage, with ``max_mass`` [kg] at the tool frame).
        rate: The samples the criterion is evaluated at [Hz] (the bus's).

    Raises:
        InvalidInput: A pose outside the limits, bad bounds, or no candidate
            within them (say which bound).
    """
    nq = arm.nq
    try:
        q0 = np.asarray(q0, dtype=float).reshape(nq)
    except ValueError as exc:
        raise InvalidInput("q0", q0, f"needs {nq} joint angles [rad]") from exc
    low, high = arm.lower_limits, arm.upper_limits
    if not (np.isfinite(q0).all() and (q0 >= low).all() and (q0 <= high).all()):
        raise InvalidInput("q0", q0.tolist(), f"must lie within {low} … {high} rad")
    for name, value in (
        ("duration", duration),
        ("max_amplitude", max_amplitude),
        ("max_speed", max_speed),
        ("rate", rate),
    ):
        if not (np.isfinite(value) and value > 0):
            raise InvalidInput(name, value, "must be > 0")
    stall = None
    if servos is not None:
        specs = [servo_spec(s) for s in servos]
        if len(specs) != nq:
            raise InvalidInput("servos", servos, f"needs one per joint ({nq})")
        stall = np.array([s.stall_torque(s.rated_voltage) for s in specs])
    noise = np.ones(nq)
    if calibration is not None:
        from .payload_model import calibration_list

        cals = calibration_list(arm, calibration)
        noise = np.array([c.noise_std or 1.0 for c in cals])
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    t[-1] = duration
    below, above = q0 - low, high - q0

    def _sides(j: int) -> list[tuple[float, float]]:
        """Joint j's (room [rad], side) options: about the pose within the
        bound and its limits, and, where a limit leaves less than the bound,
        all to the other side (an excursion of up to twice A there)."""
        options = [(min(max_amplitude, below[j], above[j]), 0.0)]
        if min(below[j], above[j]) < max_amplitude:
            wide = max(below[j], above[j])
            side = -1.0 if below[j] >= above[j] else 1.0
            options.append((min(max_amplitude, wide) / 2.0, side))
        return options

    per_joint = [
        list(itertools.product(CYCLES, PHASES, AMPLITUDE_SHARES, _sides(j)))
        for j in range(nq)
    ]
    best, reasons, load = None, set(), Payload(max_mass)
    for combo in itertools.product(*per_joint):
        columns = zip(*combo, strict=True)
        cycles, phase, share, side = (np.array(x) for x in columns)
        room, centre = side.T
        amplitude = share * room
        q, v, a = _trajectory(t, duration, q0, amplitude, cycles, phase, centre)
        speed = np.abs(v).max(axis=0)
        if (speed > max_speed).any():
            reasons.add("max_speed")
            continue
        if stall is not None:
            torque = np.array(
                [arm.joint_torques(*x, payload=load) for x in zip(q, v, a, strict=True)]
            )
            if (np.abs(torque).max(axis=0) > torque_share * stall).any():
                reasons.add("the servos' torque")
                continue
        info = _information(arm, q, v, a, noise)
        score, determined = _d_criterion(info)
        if best is None or score > best[0]:
            best = (score, determined, amplitude, cycles, phase, centre, q, speed)
    if best is None:
        raise InvalidInput(
            "plan_weighing", sorted(reasons), "no candidate within these bounds"
        )
    score, determined, amplitude, cycles, phase, centre, q, speed = best
    return WeighingPlan(
        t=t,
        q_goal=q,
        q0=q0,
        amplitude=amplitude,
        cycles=cycles,
        phase=phase,
        centre=centre,
        information=float(score),
        determined=determined,
        max_speed=speed,
        path_length=float(np.abs(np.diff(q, axis=0)).sum()),
    )


def _d_criterion(info) -> tuple[float, np.ndarray]:
    """log det over the components ``info`` determines (an eigenvalue above
    1e-9 of the largest), and which those are."""
    scale = np.sqrt(np.maximum(np.diag(info), 1e-300))
    unit = info / np.outer(scale, scale)  # scale-free: kg and kg·m alike
    determined = np.diag(info) > 1e-9 * np.diag(info).max()
    sub = unit[np.ix_(determined, determined)]
    sign, logdet = np.linalg.slogdet(sub)
    logdet = logdet + 2 * np.log(scale[determined]).sum()
    return (logdet if sign > 0 else -np.inf), determined
