"""Run a scenario on the simulated arm and servos: :func:`simulate`."""

from __future__ import annotations

import bisect
import warnings
from collections import deque
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple, Protocol

import numpy as np

from dynamics import ArmModel, InvalidInput
from dynamics.servo import LOAD_LIMIT
from estimator import Recording

from .exceptions import ScenarioError
from .friction import friction_step
from .plant import ArmPlant, BaseState, base_state, stage_attitude
from .scenario import WEIGHING_DURATION, WEIGHING_START, Scenario, Stage
from .servo_model import ServoController, ServoModel, paper_servos

#: Simulation step [s]: the servos' control loop and the integrator.
STEP = 0.002

#: A stage whose reads are saturated more often than this is said (warned).
SATURATED_SHARE = 0.2


class _Step(NamedTuple):
    """One simulation step, kept for the reads' jitter and latency."""

    t: float  # [s]
    ticks: np.ndarray  # encoder (nq,)
    duty: np.ndarray  # controller output (nq,) [register units]
    speed: np.ndarray  # joint speed after the step (nq,) [rad/s]
    emf_speed: np.ndarray  # the speed the motor's back-EMF saw (nq,) [rad/s]
    tau: np.ndarray  # true joint torque (nq,) [N·m]
    q: np.ndarray  # true joint angles (nq,) [rad]
    stuck: np.ndarray  # friction holds the joint (nq,) bool
    base: BaseState  # the UAV's motion


#: What a read takes from the step it samples: the registers after the
#: servo's latency, the truth without it.
_REGISTERS = ("ticks", "duty", "speed", "emf_speed")
_TRUTH = ("tau", "q", "stuck")


def _with_rotor_inertia(arm: ArmModel, servos: Sequence[ServoModel]) -> ArmModel:
    """``arm`` with the servos' reflected rotor inertia as its armature."""
    rotor = np.array([s.rotor_inertia for s in servos])
    if np.array_equal(arm.armature, rotor):
        return arm
    if arm.armature.any() and not np.allclose(arm.armature, rotor, rtol=1e-9, atol=0):
        raise ScenarioError(
            "arm.armature",
            arm.armature.tolist(),
            f"differs from the servos' rotor_inertia {rotor.tolist()} [kg·m²]: "
            "give one of them (or both the same)",
        )
    return ArmModel(arm.chain, armature=rotor)


class BaseProvider(Protocol):
    """Where the mount's motion comes from, step by step (the master's UAV FMU).

    ``base(t, stage)`` gives the motion for the step from ``t`` [s]
    (``stage``: the running stage's index); ``after_step`` then hands over
    the arm's state at ``t`` and its joint accelerations over the step
    [rad/s²], for the wrench the arm puts on the UAV.
    """

    def base(self, t: float, stage: int) -> BaseState: ...

    def after_step(self, t: float, stage: int, q, v, vdot, base: BaseState) -> None: ...


def _weighing_plan(arm: ArmModel, servos, stage: Stage, k: int):
    """Stage k's weighing manoeuvre (``Stage.weighing``), or None."""
    if not stage.weighing:
        return None
    from estimator.weighing import plan_weighing

    try:
        return plan_weighing(
            arm,
            np.radians(stage.pose_deg),
            duration=WEIGHING_DURATION,
            servos=[s.spec.name for s in servos],
        )
    except InvalidInput as exc:
        raise ScenarioError(f"stages[{k}].weighing", exc.value, exc.reason) from exc


def _bus_recording(
    servos, t, ticks, torque_register, speed_register, base, truth=None
) -> Recording:
    """The reads as the bus gives them, decoded by the datasheets."""
    register = {"load": "load_register", "current": "current_register"}
    register["pwm"] = "pwm_register"
    return Recording.from_raw(
        t,
        [s.spec for s in servos],
        ticks,
        **{register[servos[0].reading]: torque_register},
        speed_register=speed_register,
        voltage=servos[0].voltage,
        base=base,
        truth=truth,
    )


def _bus_registers(servos, duties, speeds, emf_speeds, noise):
    """The torque and Present Speed registers of reads (n, nq) each.

    Present Load, as a fraction: −(duty + offset + noise)/1024 (it reports
    the external load, opposite the motor's duty), at most 1023/1024.
    Present PWM: duty + offset + noise [counts], within the PWM limit.
    Present Current: the motor's current [counts] (at its duty and the
    speed its back-EMF saw, ``emf_speeds``) + offset + noise, within the
    current limit. Offsets and noise are each servo's ``load_offset`` and
    ``load_noise`` (``noise``: already drawn, in register units).
    """
    columns = []
    for j, servo in enumerate(servos):
        spec, counts = servo.spec, duties[:, j] + servo.load_offset + noise[:, j]
        if servo.reading == "load":
            reported = np.clip(-counts / 1024, -LOAD_LIMIT, LOAD_LIMIT)
            columns.append(spec.fraction_to_load_register(reported))
        elif servo.reading == "pwm":
            columns.append(
                spec.duty_to_pwm_register(np.clip(counts / spec.pwm_limit, -1, 1))
            )
        else:
            amps = servo.current(duties[:, j], emf_speeds[:, j])
            amps = amps + (servo.load_offset + noise[:, j]) * spec.current_unit
            columns.append(spec.amps_to_current_register(amps))
    speed_register = np.column_stack(
        [s.spec.rad_s_to_speed_register(speeds[:, j]) for j, s in enumerate(servos)]
    )
    return np.column_stack(columns), speed_register


def simulate(
    scenario: Scenario,
    arm: ArmModel | None = None,
    servo: Sequence[ServoModel] | None = None,
    seed: int = 0,
    step: float = STEP,
    *,
    provider: BaseProvider | None = None,
) -> Recording:
    """Simulate ``scenario`` and return what the servo bus would have read.

    The recording's ``q``, ``tau`` and ``v`` are decoded from the simulated
    Present Position, Present Load and Present Speed registers with the
    datasheet conversion only (``a`` is the speed's backward difference)
    (no calibration: what a user's servos give); the raw registers are kept in
    ``recording.raw``; ``recording.base`` is the UAV's motion (what its IMU and
    attitude estimate report); ``recording.truth`` holds ``mass`` (N,) [kg],
    ``com`` (N, 3) [m, tool frame], ``tau`` (N, nq) [N·m] the torque the
    servos really apply to the joints (motor less gear friction), ``q`` (N,
    nq) [rad] the true joint angles, ``stuck`` (N, nq) 1 where friction
    holds a joint at rest, and ``stage`` (N,) the stage index. Each read
    samples each servo at its own moment, up to its ``read_jitter`` after the
    time stamp ``t`` (registers also ``latency`` older): truth ``tau``, ``q``
    and ``stuck`` are each joint's at that moment, ``base``, ``mass``,
    ``com`` and ``stage`` those at ``t``.

    Args:
        scenario: What happens (:mod:`cosim.scenarios`).
        arm: The arm; default the paper's.
        servo: One :class:`ServoModel` per joint; default the paper's MX-28
            and AX-18A.
        seed: Seed of the sensor noise and of the reads' timing.
        step: Simulation step [s].

    The plant's rotor inertia is the servos' ``rotor_inertia``: ``arm`` is
    simulated with it as its armature (an ``arm`` without armature is fine).

    A scenario with a ``uav`` section is co-simulated with its UAV FMU
    (:func:`cosim.fmu.master.run_cosimulation`, Python estimator off);
    ``provider`` replaces the scenario's base motion (what that master uses),
    and if it has ``after_read(reads)`` it is handed each read as the bus
    reads it (:class:`ArmSimulation`'s ``on_read``), for an estimator in
    the loop.

    Raises:
        ScenarioError: As :class:`ArmSimulation`, before anything is simulated.
    """
    if provider is None and getattr(scenario, "uav", None) is not None:
        from .fmu.master import run_cosimulation

        return run_cosimulation(
            scenario, scenario.uav, arm=arm, servo=servo, seed=seed, estimator=None
        ).recording
    on_read = getattr(provider, "after_read", None)
    run = ArmSimulation(scenario, arm, servo, seed, step, on_read=on_read)
    while not run.done:
        if provider is None:
            run.advance(run.scenario_base())
        else:
            t, k = run.t, run.stage
            base = provider.base(t, k)
            q, v, vdot = run.advance(base)
            provider.after_step(t, k, q, v, vdot, base)
    return run.recording()


class ArmSimulation:
    """The arm and its servos, one simulation step at a time (:func:`simulate`).

    Step it with :meth:`advance` while not :attr:`done` (each step from
    :attr:`t` [s], in the stage :attr:`stage`), the mount's motion given per
    step (the scenario's own: :meth:`scenario_base`), then take the
    :meth:`recording`. ``on_read(reads)``, if given, is called with each read
    as the bus completes it: a :class:`~estimator.Recording` of it and the
    read before, decoded as the final recording's rows (the last one's ``a``
    from the two).

    Args:
        scenario, arm, servo, seed, step: As :func:`simulate`.
        on_read: Called with each read (above).

    Raises:
        ScenarioError: A pose outside the joint limits, servos that do not
            match the arm, servos on different supplies, a ``read_jitter``
            not below the read period, a ``step`` outside (0, half the read
            period], or an arm whose non-zero armature differs from the
            servos' rotor inertia.
    """

    def __init__(
        self,
        scenario: Scenario,
        arm: ArmModel | None = None,
        servo: Sequence[ServoModel] | None = None,
        seed: int = 0,
        step: float = STEP,
        *,
        on_read=None,
    ) -> None:
        arm = ArmModel.from_urdf() if arm is None else arm
        servos = paper_servos() if servo is None else tuple(servo)
        if len(servos) != arm.nq:
            raise ScenarioError(
                "servo", len(servos), f"needs one servo per joint ({arm.nq})"
            )
        scenario.check_limits(arm.lower_limits, arm.upper_limits)
        volts = {s.voltage for s in servos}
        if len(volts) > 1:  # the readings are decoded at one supply
            raise ScenarioError(
                "servo.voltage", sorted(volts), "must be the same for every servo"
            )
        kinds = {s.reading for s in servos}
        if len(kinds) > 1:  # a recording holds one kind of torque reading
            raise ScenarioError(
                "servo.reading", sorted(kinds), "must be the same for every servo"
            )
        if not (np.isfinite(step) and 0 < step <= 0.5 / scenario.rate):
            raise ScenarioError(
                "step", step, f"must be in (0, {0.5 / scenario.rate}] s"
            )
        jitter = np.array([s.read_jitter for s in servos])
        if jitter.max() >= 1.0 / scenario.rate:
            raise ScenarioError(
                "servo.read_jitter",
                float(jitter.max()),
                f"must be below the read period {1.0 / scenario.rate} s",
            )
        self.scenario, self.arm, self.step = scenario, arm, step
        self.servos, self.on_read = servos, on_read
        self.plant = ArmPlant(_with_rotor_inertia(arm, servos))
        self.controller = ServoController(servos)
        self.specs = specs = [s.spec for s in servos]
        # friction_step takes lists as they are (it works in plain floats)
        self.coulomb = [float(s.coulomb) for s in servos]
        self.stiction = [float(s.stiction) for s in servos]
        self.load_friction = [float(s.load_friction) for s in servos]
        self._loaded = any(self.load_friction)
        self.viscous = np.array([s.viscous for s in servos])
        self.deg_per_tick = np.array([s.deg_per_tick for s in specs])
        self.centre = np.array([s.centre_tick for s in specs])
        self.goals = [
            np.array(
                [
                    sp.rad_to_ticks(a)
                    for sp, a in zip(specs, np.radians(st.pose_deg), strict=True)
                ]
            )
            for st in scenario.stages
        ]
        # the weighing manoeuvres, planned at each such stage's pose
        self.plans = [
            _weighing_plan(arm, servos, st, k) for k, st in enumerate(scenario.stages)
        ]
        self.attitudes = [stage_attitude(st) for st in scenario.stages]
        # settling: the UAV hovers at the first stage's attitude
        self.settling = BaseState(self.attitudes[0])
        self.starts = scenario.starts
        self.ends = list(self.starts[1:])
        self.latency = np.array([s.latency for s in servos])  # each servo's own [s]
        self._latency = self.latency.tolist()
        # the last steps (_Step), for the readings' jitter and latency
        self.history: deque = deque(
            maxlen=int(np.ceil((self.latency.max() + jitter.max()) / step)) + 2
        )
        self.n_reads = n_reads = int(np.floor(scenario.duration * scenario.rate + 1e-9))
        self.read_times = np.arange(n_reads) / scenario.rate
        load_noise = np.array([s.load_noise for s in servos])
        self.load_noise = load_noise * np.random.default_rng(seed).standard_normal(
            (n_reads, arm.nq)
        )
        # when each read really samples each servo: its nominal time, a random
        # phase of the control loop later (its own stream: the noise stays put)
        self.sampled = self.read_times[:, None] + jitter * np.random.default_rng(
            [seed, 1]
        ).uniform(size=(n_reads, arm.nq))
        self.due_at = self.sampled.max(axis=1)  # every servo has answered
        self._due = self.due_at.tolist()
        self.rows: dict[str, list] = {
            key: [] for key in (*_REGISTERS, *_TRUTH, "base", "stage")
        }
        self.q = scenario.start_pose()
        self.v = np.zeros(arm.nq)
        self._stage_index = -1
        self.next_read = 0
        self.n_steps = int(np.ceil((scenario.duration + scenario.settle) / step))
        self._i = 0
        self._next_step()

    def _next_step(self) -> None:
        # plain attributes, not properties: read several times every step
        #: Every step has run.
        self.done = self._i > self.n_steps
        #: Time of the next step's start [s] (the settling runs before 0).
        self.t = -self.scenario.settle + self._i * self.step
        #: Index of the stage running at :attr:`t` (the first before 0).
        self.stage = bisect.bisect_right(self.ends, self.t)

    def scenario_base(self) -> BaseState:
        """The scenario's own motion of the mount for the next step."""
        t, k = self.t, self.stage
        if t < 0:
            return self.settling
        return base_state(
            self.scenario.stages[k], t - self.starts[k], self.attitudes[k]
        )

    def advance(self, base: BaseState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step from :attr:`t` with the mount moving as ``base``.

        Returns:
            The joint angles [rad] and speeds [rad/s] at the step's start,
            and the joint accelerations over it [rad/s²].
        """
        t, k = self.t, self.stage
        stage = self.scenario.stages[k]
        if k != self._stage_index:
            self.plant.set_payload(stage.payload_mass, stage.payload_com)
            self._stage_index = k
        q, v, step = self.q, self.v, self.step
        # the encoder, rounded as ServoSpec.rad_to_ticks does (without its
        # checks: this runs every step)
        ticks = np.rint(np.degrees(q) / self.deg_per_tick) + self.centre
        goal, plan = self.goals[k], self.plans[k]
        if plan is not None and t > self.starts[k] + WEIGHING_START:
            into = t - self.starts[k] - WEIGHING_START
            if into < plan.duration:
                angles = np.degrees(plan.goal(into))
                goal = np.rint(angles / self.deg_per_tick) + self.centre
        duty = self.controller.duty(goal, ticks, step)
        motor = self.controller.motor_torque(duty, v)
        mass, rhs = self.plant.dynamics(q, v, base)
        viscous = self.viscous * v
        coulomb, stiction = self.coulomb, self.stiction
        if self._loaded:  # BAM M3: both grow with the gearbox's torque
            gearbox = [
                lf * abs(r - m)
                for lf, r, m in zip(self.load_friction, rhs, motor, strict=True)
            ]
            coulomb = [c + g for c, g in zip(coulomb, gearbox, strict=True)]
            stiction = [s + g for s, g in zip(stiction, gearbox, strict=True)]
        friction, v_next, held = friction_step(
            mass, rhs + motor - viscous, v, step, coulomb, stiction
        )
        self.history.append(
            _Step(
                t,
                ticks,
                duty,
                v_next,
                v,
                motor + friction - viscous,
                q,
                held,
                base,
            )
        )
        while self.next_read < self.n_reads and t + 1e-12 >= self._due[self.next_read]:
            self._read(self.next_read)
            self.next_read += 1
        self.q = q + step * v_next
        self.v = v_next
        self._i += 1
        self._next_step()
        return q, v, (v_next - v) / step

    def _read(self, n: int) -> None:
        """Read ``n`` from the steps kept: per joint the newest step at its
        sampling time, its registers less its latency, the truth without."""
        history, rows, nq = self.history, self.rows, self.arm.nq
        times = [entry.t for entry in history]  # ascending
        now = self.sampled[n].tolist()
        for lag, names in ((self._latency, _REGISTERS), ([0.0] * nq, _TRUTH)):
            # per joint the last step at or before its sampling time
            pick = [
                max(bisect.bisect_right(times, now[j] - lag[j] + 1e-12) - 1, 0)
                for j in range(nq)
            ]
            for name in names:
                rows[name].append(
                    np.array([getattr(history[p], name)[j] for j, p in enumerate(pick)])
                )
        # the UAV's motion at the read's time stamp (its IMU is not the bus)
        at = bisect.bisect_right(times, self.read_times[n] + 1e-12) - 1
        rows["base"].append(history[max(at, 0)].base.motion_vector())
        rows["stage"].append(bisect.bisect_right(self.ends, self.read_times[n]))
        if self.on_read is not None:
            # this read and the one before: a is their speeds' difference
            pair = slice(max(n - 1, 0), n + 1)
            self.on_read(
                _bus_recording(
                    self.servos,
                    self.read_times[pair],
                    np.array(rows["ticks"][pair]),
                    *_bus_registers(
                        self.servos,
                        np.array(rows["duty"][pair]),
                        np.array(rows["speed"][pair]),
                        np.array(rows["emf_speed"][pair]),
                        self.load_noise[pair],
                    ),
                    np.array(rows["base"][pair]),
                )
            )

    def recording(self) -> Recording:
        """What the bus read so far, with the truth (:func:`simulate`)."""
        rows, nq = self.rows, self.arm.nq
        n = len(rows["stage"])
        duties = np.reshape(rows["duty"], (n, nq))
        speeds = np.reshape(rows["speed"], (n, nq))
        emf_speeds = np.reshape(rows["emf_speed"], (n, nq))
        torque_register, speed_register = _bus_registers(
            self.servos, duties, speeds, emf_speeds, self.load_noise[:n]
        )
        stages = self.scenario.stages
        stage_of = np.array(rows["stage"], dtype=int)
        truth = {
            "mass": np.array([stages[j].payload_mass for j in stage_of]),
            "com": np.reshape([stages[j].payload_com for j in stage_of], (n, 3)),
            "tau": np.reshape(rows["tau"], (n, nq)),
            "q": np.reshape(rows["q"], (n, nq)),
            "stuck": np.reshape(rows["stuck"], (n, nq)).astype(float),
            "stage": stage_of.astype(float),
        }
        recording = _bus_recording(
            self.servos,
            self.read_times[:n],
            np.reshape(rows["ticks"], (n, nq)),
            torque_register,
            speed_register,
            np.reshape(rows["base"], (n, 13)),
            truth,
        )
        self._say_saturation(recording, stage_of)
        return replace(recording, arm=self.arm.identity)  # it knows its arm

    def _say_saturation(self, recording: Recording, stage_of: np.ndarray) -> None:
        """Warn of stages where the servos sat at the Present Load register's
        end for more than :data:`SATURATED_SHARE` of the reads: they could not
        hold the load (a slew to a new pose saturates a few reads, as a
        position servo does; that is not said)."""
        saturated = recording.saturated.any(axis=1)
        n_stages = len(self.scenario.stages)
        counts = np.bincount(stage_of[saturated], minlength=n_stages)
        totals = np.bincount(stage_of, minlength=n_stages)
        held = [k for k in range(n_stages) if counts[k] > SATURATED_SHARE * totals[k]]
        if not held:
            return
        where = ", ".join(
            f"stages[{k}] {self.scenario.stages[k].name!r}: {int(counts[k])}"
            for k in held
        )
        warnings.warn(
            f"{self.scenario.name!r}: the servos saturated in "
            f"{int(saturated.sum())} of {len(saturated)} reads ({where}); "
            "there the load is only bounded (flagged in recording.saturated)",
            stacklevel=4,  # simulate's caller
        )
