"""What a simulated experiment does, stage by stage: :class:`Scenario`.

A scenario is a timeline of stages. In each stage the servos hold a goal pose,
the gripper holds a payload (mass and centre of mass, possibly none), and the
UAV hovers, holds a tilt, or oscillates. A change of payload between stages
is a grasp or a release; a change of pose is a move of the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .exceptions import ScenarioError
from .scenario_fields import number, numbers

#: Named directions of a base oscillation, in the world frame.
DIRECTIONS = {"horizontal": (1.0, 0.0, 0.0), "vertical": (0.0, 0.0, 1.0)}


def _positive(name: str, value: object) -> float:
    value = number(value, name)
    if value <= 0:
        raise ScenarioError(name, value, "must be > 0")
    return value


def _angles(value: object, name: str, length: int | None = None) -> tuple:
    # one joint's pose may be given as a bare number
    return numbers((value,) if np.ndim(value) == 0 else value, name, length)


#: The largest peak acceleration of an oscillating base [m/s²] (5 g).
MAX_BASE_ACCELERATION = 5 * 9.81


@dataclass(frozen=True)
class BaseOscillation:
    """The UAV moving sinusoidally along a world direction.

    Position of the mount ``p(t) = amplitude · sin(2π f (t − t0)) · direction``
    with t0 the stage's start, so velocity starts at its peak; attitude held at
    ``roll`` and ``pitch``.

    Args:
        direction: ``"horizontal"`` (world x, the arm's plane),
            ``"vertical"`` (world z) or a 3-vector (normalised).
        amplitude: [m], > 0 (the paper's "10 cm" stroke is amplitude 0.05).
        frequency: [Hz], > 0.
        roll: Held roll [rad]. pitch: Held pitch [rad].
    """

    direction: object = "horizontal"
    amplitude: float = 0.05
    frequency: float = 0.5
    roll: float = 0.0
    pitch: float = 0.0

    def __post_init__(self) -> None:
        direction = self.direction
        if isinstance(direction, str):
            if direction not in DIRECTIONS:
                raise ScenarioError(
                    "base.direction", direction, f"must be one of {sorted(DIRECTIONS)}"
                )
            direction = DIRECTIONS[direction]
        vec = np.array(numbers(direction, "base.direction", 3))
        if not vec.any():
            raise ScenarioError("base.direction", self.direction, "not a 3-vector")
        object.__setattr__(self, "direction", tuple(vec / np.linalg.norm(vec)))
        object.__setattr__(
            self, "amplitude", _positive("base.amplitude", self.amplitude)
        )
        object.__setattr__(
            self, "frequency", _positive("base.frequency", self.frequency)
        )
        object.__setattr__(self, "roll", number(self.roll, "base.roll"))
        object.__setattr__(self, "pitch", number(self.pitch, "base.pitch"))


@dataclass(frozen=True)
class BaseTilt:
    """The UAV holding an attitude (roll, then pitch) [rad], at rest."""

    roll: float = 0.0
    pitch: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "roll", number(self.roll, "base.roll"))
        object.__setattr__(self, "pitch", number(self.pitch, "base.pitch"))


#: When the weighing manoeuvre starts in its stage [s]: the simulated
#: servos settle within 1 s of a grasp (the calibration's TRANSIENT).
WEIGHING_START = 1.0
#: Its length [s] (:func:`estimator.plan_weighing`'s default).
WEIGHING_DURATION = 2.0


@dataclass(frozen=True)
class Stage:
    """One stage of a scenario.

    Args:
        name: Shown in tables and figures.
        duration: [s], > 0.
        pose_deg: Goal joint angles [°], one per joint (the paper's POS()).
        payload_mass: [kg], ≥ 0 (0: nothing in the gripper).
        payload_com: Payload centre of mass in the tool frame [m].
        base: ``None`` (hover), a :class:`BaseTilt` or a :class:`BaseOscillation`.
        weighing: Run the active weighing manoeuvre
            (:func:`estimator.plan_weighing` at the pose, with the servos'
            limits) :data:`WEIGHING_START` into the stage, once the arm has
            settled after the grasp, and return to the pose; the stage must
            last :data:`WEIGHING_START` + the manoeuvre + 1 s at least.
    """

    name: str
    duration: float
    pose_deg: tuple[float, ...]
    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base: BaseTilt | BaseOscillation | None = None
    weighing: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration", _positive("duration", self.duration))
        object.__setattr__(self, "pose_deg", _angles(self.pose_deg, "pose_deg"))
        mass = number(self.payload_mass, "payload_mass")
        if mass < 0:
            raise ScenarioError("payload_mass", self.payload_mass, "must be ≥ 0")
        object.__setattr__(self, "payload_mass", mass)
        com = numbers(self.payload_com, "payload_com", 3)
        object.__setattr__(self, "payload_com", com)
        if not isinstance(self.weighing, bool):
            raise ScenarioError("weighing", self.weighing, "must be true or false")
        least = WEIGHING_START + WEIGHING_DURATION + 1.0
        if self.weighing and self.duration < least:
            reason = f"must be ≥ {least} s for the weighing manoeuvre"
            raise ScenarioError("duration", self.duration, reason)


@dataclass(frozen=True)
class Scenario:
    """A timeline of stages, sampled by the servo bus at ``rate``.

    Args:
        name: The scenario's name.
        stages: The stages, in order.
        rate: Servo read rate [Hz], > 0 (the paper: 50 Hz).
        settle: Time simulated before t = 0 for the arm to reach the first
            pose [s], ≥ 0; not recorded.
        start_pose_deg: Where the arm is when the simulation starts [°];
            ``None``: hanging straight down (the paper's POS(0, 0)), so the
            servos lift the arm into the first pose as on the bench.
        uav: ``None``, or the UAV FMU that moves the mount
            (:class:`cosim.fmu.uav_coupling.UavCoupling`).
    """

    name: str
    stages: tuple[Stage, ...]
    rate: float = 50.0
    settle: float = 2.0
    start_pose_deg: tuple[float, ...] | None = None
    notes: str = field(default="", compare=False)
    #: A :class:`cosim.fmu.uav_coupling.UavCoupling`: the mount's motion
    #: comes from a UAV FMU (the stages' ``base`` must then be ``None``).
    uav: object = None

    def __post_init__(self) -> None:
        stages = tuple(self.stages)
        if self.uav is not None:
            from .fmu.uav_coupling import UavCoupling  # FMU tools only when used

            if not isinstance(self.uav, UavCoupling):
                raise ScenarioError("uav", self.uav, "must be a UavCoupling")
            for i, stage in enumerate(stages):
                if stage.base is not None:
                    reason = "must be None: the UAV FMU moves the base"
                    raise ScenarioError(f"stages[{i}].base", stage.base, reason)
        if not stages:
            raise ScenarioError("stages", self.stages, "needs at least one stage")
        nq = len(stages[0].pose_deg)
        for i, stage in enumerate(stages):
            if len(stage.pose_deg) != nq:
                reason = "not as many angles as stages[0].pose_deg"
                raise ScenarioError(f"stages[{i}].pose_deg", stage.pose_deg, reason)
        object.__setattr__(self, "stages", stages)
        object.__setattr__(self, "rate", _positive("rate", self.rate))
        for i, stage in enumerate(stages):
            base = stage.base
            if not isinstance(base, BaseOscillation):
                continue
            if base.frequency >= self.rate / 2:
                reason = (
                    f"must be below half the read rate ({self.rate / 2:g} Hz): "
                    "the servo bus could not follow it"
                )
                raise ScenarioError(
                    f"stages[{i}].base.frequency", base.frequency, reason
                )
            peak = (2 * np.pi * base.frequency) ** 2 * base.amplitude
            if peak > MAX_BASE_ACCELERATION:
                reason = (
                    f"with amplitude {base.amplitude:g} m the UAV would accelerate "
                    f"at {peak:.3g} m/s², over {MAX_BASE_ACCELERATION:g} m/s² "
                    "(5 g: no multirotor does that)"
                )
                raise ScenarioError(
                    f"stages[{i}].base.frequency", base.frequency, reason
                )
        settle = number(self.settle, "settle")
        if settle < 0:
            raise ScenarioError("settle", self.settle, "must be ≥ 0")
        object.__setattr__(self, "settle", settle)
        if self.start_pose_deg is not None:
            start = _angles(self.start_pose_deg, "start_pose_deg", nq)
            object.__setattr__(self, "start_pose_deg", start)

    @property
    def duration(self) -> float:
        """Recorded length [s]."""
        return float(sum(s.duration for s in self.stages))

    @property
    def starts(self) -> np.ndarray:
        """Start time of each stage [s]."""
        return np.concatenate(
            [[0.0], np.cumsum([s.duration for s in self.stages])[:-1]]
        )

    def start_pose(self) -> np.ndarray:
        """The arm's angles when the simulation starts [rad]."""
        if self.start_pose_deg is None:
            return np.zeros(len(self.stages[0].pose_deg))
        return np.radians(self.start_pose_deg)

    def check_limits(self, lower, upper) -> None:
        """Raise :class:`ScenarioError` if a pose leaves the joint limits [rad]."""
        if len(self.stages[0].pose_deg) != len(lower):
            stage = self.stages[0]
            raise ScenarioError(
                "stages[0].pose_deg",
                stage.pose_deg,
                f"needs {len(lower)} angles (stage {stage.name!r})",
            )
        start = self.start_pose()
        if ((start < lower) | (start > upper)).any():
            raise ScenarioError(
                "start_pose_deg", self.start_pose_deg, "outside the joint limits"
            )
        for k, stage in enumerate(self.stages):
            q = np.radians(stage.pose_deg)
            bad = (q < lower) | (q > upper)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ScenarioError(
                    f"stages[{k}].pose_deg[{j}]",
                    stage.pose_deg[j],
                    f"(stage {stage.name!r}) outside the joint limits "
                    f"[{np.degrees(lower[j]):.1f}°, "
                    f"{np.degrees(upper[j]):.1f}°]",
                )
