"""A fixed-step co-simulation master: a UAV FMU, the Drake arm, the estimator.

At every coupling step h (a multiple of the arm's 2 ms step), from time t:

1. the UAV FMU's outputs at t → the mount's motion (:class:`MountMotion`,
   differentiating what the FMU does not give);
2. the Drake arm and servo simulation (:func:`cosim.simulation.simulate`)
   steps with that motion, held over h; the servo bus reads at its rate;
3. the wrench of the arm with its true payload on the UAV over [t, t + h]
   (:meth:`dynamics.ArmModel.mount_wrench`, with the arm's mean joint
   accelerations over the interval), the feed-forward (the mass and centre
   of mass, mount frame, of the arm plus the payload it is told of), the
   constants and tables → the FMU's inputs;
4. the FMU steps from t to t + h.

Each servo read goes to the estimator as the bus reads it (Python or the
exported FMU, :mod:`cosim.fmu.loop_estimator`); with ``feed_forward=
"estimate"`` (or ``"valid"``) its latest estimate is the payload fed
forward, so the UAV flies with the estimate. ``"true"`` feeds the true
payload, ``"arm"`` the arm alone (no estimate).

The arm leads and the UAV follows (Gauss–Seidel), but the UAV's motion
reaches the arm a step late (no iteration). That is unstable as it stands
for a heavy arm: its wrench is affine in the UAV's acceleration,
w = w₀ − I_c·a (I_c the arm's composite spatial inertia about the mount),
so fed back a step late the arm's inertia acts as a loop of gain about
I_c/M_UAV, near or above 1 in rotation for the paper's arm under hector's
quadrotor (the run diverged 0.48 s into the arm's lift). So the UAV
acceleration that enters the wrench is first-order filtered,
f ← f + α (a − f) with α = 1 − exp(−h/τ) (``UavCoupling.inertia_filter`` =
τ, default 5h: α ≈ 0.18): the loop f_{k+1} = (1 − α(1 + g)) f_k + α c is
stable for g < 2/α − 1 ≈ 10, and its fixed point is the implicit solution,
so only the arm's reaction to fast changes of the UAV's acceleration lags,
by about τ. Gravity, the arm's own motion and the UAV's rotation rate enter
unfiltered.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics import ArmModel, BaseMotion, Payload

from ..exceptions import ScenarioError
from ..plant import BaseState
from ..scenario import Scenario
from ..simulation import STEP, ArmSimulation
from .fmu_slave import FmuSlave
from .loop_estimator import FmuLoopEstimator, PythonLoopEstimator
from .uav_coupling import MountMotion, MountSample, UavCoupling

#: The coupling's input keys the arm feeds, in the order they are written.
ARM_INPUTS = ("wrench", "payload_mass", "payload_com")

#: Joint travel [rad] after which the fed-forward centre of mass is worked
#: out again: 1 mrad moves it 0.15 mm at the paper arm's 0.18 m reach.
HANGING_TRAVEL = 1e-3

#: What the UAV's controller may be told of the payload.
FEED_FORWARDS = ("true", "estimate", "valid", "arm")


class MovingBaseState(BaseState):
    """A mount that also rotates: ω and α given (world frame, Drake's)."""

    __slots__ = ("_vector", "angular_acceleration", "angular_velocity")

    def __init__(self, sample: MountSample) -> None:
        motion = BaseMotion.from_vector(sample.base)
        super().__init__(
            motion, sample.position, sample.velocity, motion.linear_acceleration
        )
        # d/dt (R ω_M) = R α_M, since ω × ω = 0: both rotate alike
        self.angular_velocity = motion.rotation @ motion.angular_velocity
        self.angular_acceleration = motion.rotation @ motion.angular_acceleration
        self._vector = motion.as_vector()

    def motion_vector(self) -> np.ndarray:
        """The 13 numbers of :meth:`dynamics.BaseMotion.as_vector` (mount ω, α)."""
        return self._vector


@dataclass(frozen=True)
class CosimResult:
    """What :func:`run_cosimulation` returns.

    Attributes:
        recording: The servo bus's :class:`~estimator.Recording` (its ``base``
            the UAV FMU's mount motion).
        uav: Per coupling step: ``t`` (N,) [s], ``position`` and
            ``velocity`` (N, 3) world [m], [m/s], ``base`` (N, 13)
            :meth:`~dynamics.BaseMotion.as_vector` rows, ``wrench`` (N, 6)
            the arm's on the UAV, mount frame [N], [N·m].
        estimates: Per servo read (``recording.t``): ``mass`` [kg],
            ``mass_std`` [kg], ``com`` (N, 3) [m, tool frame], ``com_std``,
            ``valid``, ``settled`` (0/1); empty without an estimator.
    """

    recording: object
    uav: dict
    estimates: dict


class UavLink:
    """The master's coupling logic, apart from how the UAV is stepped.

    One coupling step h from ``t0``: :meth:`motion` turns the UAV's outputs
    at ``t0`` (:attr:`UavCoupling.output_names` order) into the mount's
    motion the arm runs on; after each arm step, :meth:`after_step` hands
    over the arm's state and returns, after the last step of the
    interval, the UAV's inputs over [t0, t0 + h] (:attr:`input_names`
    order: the arm's wrench and feed-forward, then the constants and
    tables at ``t0``), else ``None``. :func:`run_cosimulation` steps the
    UAV FMU with them; :class:`cosim.drake_loop.ArmSystem` puts them on a
    Drake port.

    Args:
        scenario: The scenario (its stages' payloads).
        coupling: The :class:`UavCoupling`.
        run: The arm's :class:`~cosim.simulation.ArmSimulation` (its plant
            gives the wrench at each step's state).
        estimator: What :meth:`payload` is asked of for the feed-forward (a
            loop estimator, :mod:`cosim.fmu.loop_estimator`), or ``None``.
        fed: One of :data:`FEED_FORWARDS`.
    """

    def __init__(
        self,
        scenario: Scenario,
        coupling: UavCoupling,
        run: ArmSimulation,
        estimator,
        fed: str,
    ) -> None:
        arm = run.arm
        self.coupling, self.plant = coupling, run.plant
        self.estimator, self.fed = estimator, fed
        self.mass_properties = arm.casadi_twin().mass_properties
        self._hanging_at: tuple | None = None  # (told payload, q [rad])
        self.every = coupling.steps_per_coupling
        self.motion_of = MountMotion(coupling)
        self._arm_keys = tuple(k for k in ARM_INPUTS if k in coupling.inputs)
        arm_names = [n for k in ARM_INPUTS for n in coupling.inputs.get(k, ())]
        self.others = (*coupling.constants, *coupling.tables)
        self.input_names = (*arm_names, *self.others)
        self.payloads = [
            Payload(s.payload_mass, s.payload_com) for s in scenario.stages
        ]
        self.count = 0
        tau = coupling.inertia_filter
        self.alpha = 1.0 if tau == 0 else -np.expm1(-coupling.step / tau)
        self.filtered: np.ndarray | None = None  # α [rad/s²], a [m/s²]
        self.t_start, self.v_start = 0.0, np.zeros(arm.nq)  # [s], [rad/s]
        self.rows: dict[str, list] = {
            k: [] for k in ("t", "position", "velocity", "base", "wrench")
        }

    @property
    def at_coupling(self) -> bool:
        """The next arm step starts a coupling step."""
        return self.count % self.every == 0

    def motion(self, t: float, outputs) -> MovingBaseState:
        """The mount's motion over the coupling step from ``t`` [s]."""
        sample = self.motion_of.update(outputs)
        self.rows["t"].append(t)
        self.rows["position"].append(sample.position)
        self.rows["velocity"].append(sample.velocity)
        self.rows["base"].append(sample.base)
        return MovingBaseState(sample)

    def after_step(self, t, stage, q, v, vdot, base) -> np.ndarray | None:
        """The arm has stepped from ``t`` (:meth:`ArmSimulation.advance`'s
        returns): the UAV's inputs if that ends a coupling step, else None."""
        if self.count % self.every == 0:
            self.t_start, self.v_start = t, v  # advance hands a new array
        self.count += 1
        if self.count % self.every:
            return None  # the arm is still inside this coupling step
        # The arm has run through [t_start, t_start + h] on the UAV's motion
        # at t_start; the UAV now follows over the same interval with the
        # arm's mean wrench there: the joints' mean acceleration over it is
        # exactly (v_end − v_start)/h. One 2 ms step's acceleration held
        # over h would hand the UAV h/(2 ms) times that step's impulse of
        # the servos' dither.
        if self.every == 1:  # the step's own acceleration is that mean
            mean_vdot = vdot
        else:
            v_end = np.asarray(v) + np.asarray(vdot) * STEP
            mean_vdot = (v_end - self.v_start) / self.coupling.step
        payload = self.payloads[stage]
        # the plant's wrench at the step's state: ArmModel.mount_wrench's to
        # 1e-15 (tests/test_plant.py), from what the step computed anyway
        wrench = self.plant.mount_wrench(mean_vdot, self._inertial(base))
        self.rows["wrench"].append(wrench)
        values = self._arm_inputs(q, wrench, payload)
        if self.others:
            table = self.coupling.input_values(self.t_start)
            values = np.r_[values, [table[n] for n in self.others]]
        return values

    def _inertial(self, base) -> np.ndarray:
        """The UAV's accelerations for the wrench, filtered (module doc): α
        and a (6,), world frame [rad/s², m/s²] (α filtered in the mount's)."""
        motion = base.attitude  # the BaseMotion behind the state
        a = base.motion_vector()[7:]  # α (mount frame), a (world)
        if self.filtered is None:
            self.filtered = a
        f = self.filtered = self.filtered + self.alpha * (a - self.filtered)
        return np.concatenate([motion.rotation @ f[:3], f[3:]])

    def _arm_inputs(self, q, wrench, payload) -> np.ndarray:
        """The FMU's arm inputs, in :data:`ARM_INPUTS` order: the wrench, and
        the mass and centre of mass (mount frame) hanging at the mount as
        the feed-forward knows them: the arm plus the payload it is told of."""
        keys = self._arm_keys
        if keys == ("wrench",):
            return wrench
        values = {"wrench": wrench}
        if len(keys) > ("wrench" in keys):
            if self.fed in ("estimate", "valid"):
                told = self.estimator.payload(self.fed)
            else:
                told = payload if self.fed == "true" else None
            values["payload_mass"], values["payload_com"] = self._hanging(q, told)
        return np.concatenate([values[k] for k in keys] or [np.zeros(0)])

    def _hanging(self, q, told) -> tuple[np.ndarray, np.ndarray]:
        """Mass [kg] and CoM [m, mount frame] of arm plus ``told`` payload:
        :meth:`ArmModel.composite_inertia`'s, through the twin, and again
        only when the told payload changes or a joint has moved past
        :data:`HANGING_TRAVEL` (a held arm barely moves from step to step)."""
        last = self._hanging_at
        if last is None or last[0] is not told or _moved(q, last[1]):
            pi = np.zeros(10) if told is None else told.dynamic_parameters()
            mass, com = self.mass_properties(q, pi)
            self._hanging_value = (np.array([float(mass)]), np.asarray(com).ravel())
            self._hanging_at = (told, np.array(q, dtype=float))
        return self._hanging_value

    def trajectory(self) -> dict[str, np.ndarray]:
        """:attr:`CosimResult.uav`: the coupling steps that ran to their end."""
        n = len(self.rows["wrench"])  # the last read may have no step after it
        return {k: np.array(v[:n]) for k, v in self.rows.items()}


def _moved(q: np.ndarray, q0: np.ndarray) -> bool:
    """A joint has moved past :data:`HANGING_TRAVEL` from ``q0``."""
    return any(abs(d) > HANGING_TRAVEL for d in (q - q0).tolist())


def _check_names(slave: FmuSlave, coupling: UavCoupling) -> None:
    # every name before the first step: a typo found 30 s into a run is lost time
    slave.check(coupling.output_names)
    inputs = [n for ns in coupling.inputs.values() for n in ns]
    slave.check([*inputs, *coupling.constants, *coupling.tables], causality="input")


def run_cosimulation(
    scenario: Scenario,
    uav: UavCoupling | None = None,
    *,
    arm: ArmModel | None = None,
    servo: Sequence | None = None,
    estimator: str | None = "python",
    calibration=None,
    estimator_options: dict | None = None,
    fmi_version: int = 2,
    seed: int = 0,
    feed_forward: str = "true",
) -> CosimResult:
    """Co-simulate ``scenario`` with the UAV FMU of ``uav`` (default ``scenario.uav``).

    Args:
        scenario: Stages (poses, payloads) and the servo read rate; its
            stages have no ``base`` (the FMU moves the mount).
        uav: The coupling (:class:`UavCoupling`).
        arm: The arm; default the paper's. servo: Its servos (as simulate).
        estimator: ``"python"`` (:class:`~estimator.OnlineEstimator`),
            ``"fmu"`` (the exported estimator FMU, FMI ``fmi_version``) or
            ``None``.
        calibration: The estimator's servo calibration (as for
            :class:`~estimator.OnlineEstimator`; ``None``: identity).
        estimator_options: The estimator's keywords (``noise_std``, ...).
        seed: Seed of the servo noise and read timing.
        feed_forward: What the coupling's ``payload_mass`` and
            ``payload_com`` inputs are told hangs at the mount besides the
            arm: ``"true"`` the stage's payload; ``"estimate"`` the
            estimator's last good estimate, ``"valid"`` its last while
            ``valid`` (:mod:`cosim.fmu.loop_estimator`; nothing before
            one); ``"arm"`` nothing.

    Raises:
        ScenarioError: No coupling, a bad estimator choice, or a scenario
            the simulator refuses.
        FmuError: The FMU cannot be loaded, lacks a mapped variable (named),
            or fails a step.
    """
    uav = scenario.uav if uav is None else uav
    if not isinstance(uav, UavCoupling):
        raise ScenarioError("uav", uav, "needs a UavCoupling (the scenario has none)")
    if estimator not in ("python", "fmu", None):
        raise ScenarioError("estimator", estimator, "must be 'python', 'fmu' or None")
    if feed_forward not in FEED_FORWARDS:
        reason = f"must be one of {', '.join(FEED_FORWARDS)}"
        raise ScenarioError("feed_forward", feed_forward, reason)
    if feed_forward in ("estimate", "valid") and estimator is None:
        raise ScenarioError("feed_forward", feed_forward, "needs an estimator")
    arm = ArmModel.from_urdf() if arm is None else arm
    options = dict(estimator_options or {})
    loop = None
    if estimator == "python":
        loop = PythonLoopEstimator(arm, calibration, options)
    elif estimator == "fmu":
        loop = FmuLoopEstimator(arm, calibration, options, fmi_version)
    start = -scenario.settle
    try:
        with FmuSlave(uav.fmu, "uav", dict(uav.parameters), start_time=start) as slave:
            _check_names(slave, uav)
            on_read = None if loop is None else loop.update
            run = ArmSimulation(scenario, arm, servo, seed, STEP, on_read=on_read)
            link = UavLink(scenario, uav, run, loop, feed_forward)
            # the names every step reads and writes, bound once (each call
            # then costs about 1 µs instead of fmpy's 9)
            read = slave.reader(uav.output_names)
            write = slave.writer(link.input_names) if link.input_names else None
            while not run.done:
                t, k = run.t, run.stage
                if link.at_coupling:
                    base = link.motion(t, read())
                inputs = link.after_step(t, k, *run.advance(base), base)
                if inputs is not None:
                    if write is not None:
                        write(inputs)
                    slave.step(link.t_start, uav.step)
            recording = run.recording()
    finally:
        if loop is not None:
            loop.close()
    estimates = {} if loop is None else loop.arrays()
    return CosimResult(recording, link.trajectory(), estimates)
