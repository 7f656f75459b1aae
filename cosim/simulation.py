"""Run a scenario on the simulated arm and servos: :func:`simulate`."""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np

from dynamics import ArmModel
from dynamics.servo import LOAD_LIMIT
from estimator import Recording

from .exceptions import ScenarioError
from .friction import friction_step
from .plant import ArmPlant, BaseState, base_state, stage_attitude
from .scenario import Scenario
from .servo_model import ServoController, ServoModel, paper_servos

#: Simulation step [s]: the servos' control loop and the integrator.
STEP = 0.002


class _Step(NamedTuple):
    """One simulation step, kept for the reads' jitter and latency."""

    t: float  # [s]
    ticks: np.ndarray  # encoder (nq,)
    duty: np.ndarray  # controller output (nq,) [register units]
    speed: np.ndarray  # joint speed after the step (nq,) [rad/s]
    tau: np.ndarray  # true joint torque (nq,) [N·m]
    q: np.ndarray  # true joint angles (nq,) [rad]
    stuck: np.ndarray  # friction holds the joint (nq,) bool
    base: BaseState  # the UAV's motion


#: What a read takes from the step it samples: the registers after the
#: servo's latency, the truth without it.
_REGISTERS, _TRUTH = ("ticks", "duty", "speed"), ("tau", "q", "stuck")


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


def _bus_recording(
    specs, voltage, t, ticks, load_register, speed_register, base, truth=None
) -> Recording:
    """The reads as the bus gives them, decoded by the datasheets."""
    return Recording.from_raw(
        t,
        specs,
        ticks,
        load_register=load_register,
        speed_register=speed_register,
        voltage=voltage,
        base=base,
        truth=truth,
    )


def _bus_registers(specs, offset, duties, speeds, noise):
    """Present Load and Present Speed registers of reads (n, nq) each.

    Present Load, as a fraction: −(duty + offset + noise)/1024 (it reports
    the external load, opposite the motor's duty), at most 1023/1024.
    """
    reported = np.clip(-(duties + offset + noise) / 1024, -LOAD_LIMIT, LOAD_LIMIT)
    load_register = np.column_stack(
        [sp.fraction_to_load_register(reported[:, j]) for j, sp in enumerate(specs)]
    )
    speed_register = np.column_stack(
        [sp.rad_s_to_speed_register(speeds[:, j]) for j, sp in enumerate(specs)]
    )
    return load_register, speed_register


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
    reads it, the last sample of ``reads``: a :class:`~estimator.Recording`
    of it and the read before, decoded as the returned recording's rows (the
    last one's ``a`` from the two), for an estimator in the loop.

    Raises:
        ScenarioError: A pose outside the joint limits, servos that do not
            match the arm, servos on different supplies, a ``read_jitter``
            not below the read period, a ``step`` outside (0, half the read
            period], or an arm whose non-zero armature differs from the
            servos' rotor inertia — before anything is simulated.
    """
    if provider is None and getattr(scenario, "uav", None) is not None:
        from .fmu.master import run_cosimulation

        return run_cosimulation(
            scenario, scenario.uav, arm=arm, servo=servo, seed=seed, estimator=None
        ).recording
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
    if not (np.isfinite(step) and 0 < step <= 0.5 / scenario.rate):
        raise ScenarioError("step", step, f"must be in (0, {0.5 / scenario.rate}] s")
    jitter = np.array([s.read_jitter for s in servos])
    if jitter.max() >= 1.0 / scenario.rate:
        raise ScenarioError(
            "servo.read_jitter",
            float(jitter.max()),
            f"must be below the read period {1.0 / scenario.rate} s",
        )
    plant = ArmPlant(_with_rotor_inertia(arm, servos))
    controller = ServoController(servos)
    specs = [s.spec for s in servos]
    coulomb = np.array([s.coulomb for s in servos])
    stiction = np.array([s.stiction for s in servos])
    viscous = np.array([s.viscous for s in servos])
    deg_per_tick = np.array([s.deg_per_tick for s in specs])
    centre = np.array([s.centre_tick for s in specs])
    goals = [
        np.array(
            [
                sp.rad_to_ticks(a)
                for sp, a in zip(specs, np.radians(st.pose_deg), strict=True)
            ]
        )
        for st in scenario.stages
    ]
    attitudes = [stage_attitude(st) for st in scenario.stages]
    # settling: the UAV hovers at the first stage's attitude
    settling = BaseState(attitudes[0])
    starts = scenario.starts
    ends = list(starts[1:])
    latency = np.array([s.latency for s in servos])  # each servo's own [s]
    # the last steps (_Step), for the readings' jitter and latency
    history: deque = deque(
        maxlen=int(np.ceil((latency.max() + jitter.max()) / step)) + 2
    )

    n_reads = int(np.floor(scenario.duration * scenario.rate + 1e-9))
    read_times = np.arange(n_reads) / scenario.rate
    load_noise = np.array([s.load_noise for s in servos])
    load_noise = load_noise * np.random.default_rng(seed).standard_normal(
        (n_reads, arm.nq)
    )
    # when each read really samples each servo: its nominal time, a random
    # phase of the control loop later (its own stream: the noise stays put)
    sampled = read_times[:, None] + jitter * np.random.default_rng([seed, 1]).uniform(
        size=(n_reads, arm.nq)
    )
    due_at = sampled.max(axis=1)  # the step at which every servo has answered
    rows = {key: [] for key in (*_REGISTERS, *_TRUTH, "base", "stage")}
    offset = np.array([s.load_offset for s in servos])
    on_read = getattr(provider, "after_read", None)
    q = scenario.start_pose()
    v = np.zeros(arm.nq)
    stage_index = -1
    next_read = 0
    n_steps = int(np.ceil((scenario.duration + scenario.settle) / step))
    for i in range(n_steps + 1):
        t = -scenario.settle + i * step
        k = bisect.bisect_right(ends, t)  # the stage running at t (first before 0)
        stage = scenario.stages[k]
        if k != stage_index:
            plant.set_payload(stage.payload_mass, stage.payload_com)
            stage_index = k
        if provider is not None:
            base = provider.base(t, k)
        elif t < 0:
            base = settling
        else:
            base = base_state(stage, t - starts[k], attitudes[k])
        # the encoder, rounded as ServoSpec.rad_to_ticks does (without its
        # checks: this runs every step)
        ticks = np.rint(np.degrees(q) / deg_per_tick) + centre
        duty = controller.duty(goals[k], ticks, step)
        motor = controller.motor_torque(duty, v)
        mass, rhs = plant.dynamics(q, v, base)
        friction, v_next, held = friction_step(
            mass, rhs + motor - viscous * v, v, step, coulomb, stiction
        )
        history.append(
            _Step(t, ticks, duty, v_next, motor + friction - viscous * v, q, held, base)
        )
        while next_read < n_reads and t + 1e-12 >= due_at[next_read]:
            # per joint the newest step at its sampling time: its registers
            # less its latency, the truth without (the oldest kept until then)
            times = np.array([entry.t for entry in history])
            now = sampled[next_read]
            for lag, names in ((latency, _REGISTERS), (np.zeros(arm.nq), _TRUTH)):
                due = (times[:, None] <= (now - lag)[None, :] + 1e-12).sum(axis=0)
                pick = np.maximum(due - 1, 0)
                for name in names:
                    rows[name].append(
                        np.array(
                            [getattr(history[p], name)[j] for j, p in enumerate(pick)]
                        )
                    )
            # the UAV's motion at the read's time stamp (its IMU is not the bus)
            at = int((times <= read_times[next_read] + 1e-12).sum()) - 1
            rows["base"].append(history[max(at, 0)].base.motion_vector())
            rows["stage"].append(bisect.bisect_right(ends, read_times[next_read]))
            if on_read is not None:
                # this read and the one before: a is their speeds' difference
                pair = slice(max(next_read - 1, 0), next_read + 1)
                window = _bus_recording(
                    specs,
                    servos[0].voltage,
                    read_times[pair],
                    np.array(rows["ticks"][pair]),
                    *_bus_registers(
                        specs,
                        offset,
                        np.array(rows["duty"][pair]),
                        np.array(rows["speed"][pair]),
                        load_noise[pair],
                    ),
                    np.array(rows["base"][pair]),
                )
                on_read(window)
            next_read += 1
        if provider is not None:
            provider.after_step(t, k, q, v, (v_next - v) / step, base)
        q = q + step * v_next
        v = v_next
    duties = np.reshape(rows["duty"], (n_reads, arm.nq))
    speeds = np.reshape(rows["speed"], (n_reads, arm.nq))
    load_register, speed_register = _bus_registers(
        specs, offset, duties, speeds, load_noise
    )
    stage_of = np.array(rows["stage"])
    masses = np.array([scenario.stages[j].payload_mass for j in stage_of])
    coms = np.array([scenario.stages[j].payload_com for j in stage_of])
    truth = {
        "mass": masses,
        "com": coms,
        "tau": np.array(rows["tau"]),
        "q": np.array(rows["q"]),
        "stuck": np.array(rows["stuck"], dtype=float),
        "stage": stage_of.astype(float),
    }
    return _bus_recording(
        specs,
        servos[0].voltage,
        read_times,
        np.array(rows["ticks"]),
        load_register,
        speed_register,
        np.array(rows["base"]),
        truth,
    )
