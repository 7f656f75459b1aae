"""Run a scenario on the simulated arm and servos: :func:`simulate`."""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Sequence

import numpy as np

from dynamics import ArmModel
from estimator import Recording

from .exceptions import ScenarioError
from .friction import friction_step
from .plant import ArmPlant, BaseState, base_state
from .scenario import Scenario
from .servo_model import DUTY_MAX, ServoController, ServoModel, paper_servos

#: Simulation step [s]: the servos' control loop and the integrator.
STEP = 0.002


def _load_register(duty: np.ndarray, rng, servos) -> np.ndarray:
    """Present Load [register] for each duty: magnitude, bit 10 for CW."""
    noise = np.array([s.load_noise for s in servos]) * rng.standard_normal(len(servos))
    reported = duty + np.array([s.load_offset for s in servos]) + noise
    magnitude = np.clip(np.round(np.abs(reported)), 0, DUTY_MAX)
    # the register reports the external load's direction: opposite the motor's
    cw = (reported > 0) & (magnitude > 0)
    return (magnitude + 1024 * cw).astype(np.int64)


def simulate(
    scenario: Scenario,
    arm: ArmModel | None = None,
    servo: Sequence[ServoModel] | None = None,
    seed: int = 0,
    step: float = STEP,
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
    holds a joint at rest, and ``stage`` (N,) the stage index.

    Args:
        scenario: What happens (:mod:`cosim.scenarios`).
        arm: The arm; default the paper's.
        servo: One :class:`ServoModel` per joint; default the paper's MX-28
            and AX-18A.
        seed: Seed of the sensor noise.
        step: Simulation step [s].

    Raises:
        ScenarioError: A pose outside the joint limits, or servos that do not
            match the arm — before anything is simulated.
    """
    arm = ArmModel.from_urdf() if arm is None else arm
    servos = paper_servos() if servo is None else tuple(servo)
    if len(servos) != arm.nq:
        raise ScenarioError(
            "servo", len(servos), f"needs one servo per joint ({arm.nq})"
        )
    scenario.check_limits(arm.lower_limits, arm.upper_limits)
    if not (np.isfinite(step) and 0 < step <= 0.5 / scenario.rate):
        raise ScenarioError("step", step, f"must be in (0, {0.5 / scenario.rate}] s")
    rng = np.random.default_rng(seed)
    plant = ArmPlant(arm, [s.rotor_inertia for s in servos])
    controller = ServoController(servos)
    specs = [s.spec for s in servos]
    coulomb = np.array([s.coulomb for s in servos])
    stiction = np.array([s.stiction for s in servos])
    viscous = np.array([s.viscous for s in servos])
    rad_per_tick = np.radians([s.deg_per_tick for s in specs])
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
    starts = scenario.starts
    ends = list(starts[1:])
    latency = max(s.latency for s in servos)
    history: deque = deque(maxlen=int(np.ceil(latency / step)) + 2)

    q = scenario.start_pose()
    v = np.zeros(arm.nq)
    stage_index = -1
    n_reads = int(np.floor(scenario.duration * scenario.rate + 1e-9))
    read_times = np.arange(n_reads) / scenario.rate
    keys = ("ticks", "load", "speed", "tau", "q", "stuck", "base", "stage")
    rows = {key: [] for key in keys}
    next_read = 0
    n_steps = int(np.ceil((scenario.duration + scenario.settle) / step))
    for i in range(n_steps + 1):
        t = -scenario.settle + i * step
        k = bisect.bisect_right(ends, t)  # the stage running at t (first before 0)
        stage = scenario.stages[k]
        if k != stage_index:
            plant.set_payload(stage.payload_mass, stage.payload_com)
            stage_index = k
        if t < 0:  # settling: the UAV hovers at the first stage's attitude
            base = base_state(stage, 0.0)
            base = BaseState(base.rotation, np.zeros(3), np.zeros(3), np.zeros(3))
        else:
            base = base_state(stage, t - starts[k])
        ticks = np.round(q / rad_per_tick) + centre  # the encoder
        duty = controller.duty(goals[k], ticks, step)
        motor = controller.motor_torque(duty, v)
        mass, rhs = plant.dynamics(q, v, base)
        friction, v_next, held = friction_step(
            mass, rhs + motor - viscous * v, v, step, coulomb, stiction
        )
        history.append(
            (
                t,
                ticks,
                duty,
                motor + friction - viscous * v,
                q.copy(),
                held,
                base,
                k,
                v_next,
            )
        )
        while next_read < n_reads and t + 1e-12 >= read_times[next_read]:
            old = history[0] if latency > 0 else history[-1]
            for entry in history:
                if entry[0] <= t - latency + 1e-12:
                    old = entry
            _, r_ticks, r_duty, _, _, _, _, _, r_speed = old
            rows["ticks"].append(r_ticks)
            rows["load"].append(_load_register(r_duty, rng, servos))
            rows["speed"].append(
                [
                    sp.rad_s_to_speed_register(w)
                    for sp, w in zip(specs, r_speed, strict=True)
                ]
            )
            _, _, _, applied, q_true, stuck, b, kk, _ = history[-1]
            rows["tau"].append(applied)
            rows["q"].append(q_true)
            rows["stuck"].append(stuck)
            rows["base"].append(b.motion().as_vector())
            rows["stage"].append(kk)
            next_read += 1
        q = q + step * v_next
        v = v_next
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
    return Recording.from_raw(
        read_times,
        specs,
        np.array(rows["ticks"]),
        load_register=np.array(rows["load"]),
        speed_register=np.array(rows["speed"]),
        voltage=servos[0].voltage,
        base=np.array(rows["base"]),
        truth=truth,
    )
