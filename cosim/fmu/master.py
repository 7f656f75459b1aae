"""A fixed-step co-simulation master: a UAV FMU, the Drake arm, the estimator.

At every coupling step h (a multiple of the arm's 2 ms step), from time t:

1. the UAV FMU's outputs at t → the mount's motion (:class:`MountMotion`,
   differentiating what the FMU does not give);
2. the Drake arm and servo simulation (:func:`cosim.simulation.simulate`)
   steps with that motion, held over h; the servo bus reads at its rate;
3. the wrench of the arm with its true payload on the UAV at t
   (:meth:`dynamics.ArmModel.mount_wrench`, with the arm's joint
   accelerations over its first 2 ms step), the payload's mass and centre of
   mass (mount frame), the constants and tables → the FMU's inputs;
4. the FMU steps from t to t + h.

Both sides see each other's values at t (an explicit, Jacobi-style
coupling: one step of delay, no iteration). That is unstable as it stands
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
unfiltered. The estimator does not act on
either, so it runs on the finished recording: the Python
:class:`~estimator.OnlineEstimator` or the exported estimator FMU, one
update per servo read.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics import ArmModel, BaseMotion, Payload

from ..exceptions import ScenarioError
from ..plant import BaseState
from ..scenario import Scenario
from ..simulation import STEP, simulate
from .fmu_slave import FmuSlave
from .uav_coupling import MountMotion, MountSample, UavCoupling

#: The coupling's input keys the arm feeds, in the order they are written.
ARM_INPUTS = ("wrench", "payload_mass", "payload_com")

#: The estimator outputs the master returns (arrays, one row per read).
ESTIMATE_FIELDS = ("mass", "mass_std", "com", "com_std", "valid", "settled")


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


class _UavProvider:
    """The UAV FMU as :class:`cosim.simulation.BaseProvider`."""

    def __init__(self, scenario: Scenario, coupling: UavCoupling, slave, arm) -> None:
        self.scenario, self.coupling, self.slave, self.arm = (
            scenario,
            coupling,
            slave,
            arm,
        )
        self.every = coupling.steps_per_coupling
        self.motion = MountMotion(coupling)
        # the names every step reads and writes, bound once (each call then
        # costs about 1 µs instead of fmpy's 9)
        self.read_outputs = slave.real_reader(coupling.output_names)
        arm_inputs = [n for k in ARM_INPUTS for n in coupling.inputs.get(k, ())]
        self.write_arm_inputs = slave.real_writer(arm_inputs) if arm_inputs else None
        self.payloads = [
            Payload(s.payload_mass, s.payload_com) for s in scenario.stages
        ]
        self.count = 0
        self.state: MovingBaseState | None = None
        tau = coupling.inertia_filter
        self.alpha = 1.0 if tau == 0 else -np.expm1(-coupling.step / tau)
        self.filtered: np.ndarray | None = None  # α [rad/s²], a [m/s²]
        self.t_start, self.v_start = 0.0, np.zeros(arm.nq)  # [s], [rad/s]
        self.rows: dict[str, list] = {
            k: [] for k in ("t", "position", "velocity", "base", "wrench")
        }

    def base(self, t: float, stage: int) -> BaseState:
        if self.count % self.every == 0:
            sample = self.motion.update(self.read_outputs())
            self.state = MovingBaseState(sample)
            self.rows["t"].append(t)
            self.rows["position"].append(sample.position)
            self.rows["velocity"].append(sample.velocity)
            self.rows["base"].append(sample.base)
        return self.state

    def after_step(self, t, stage, q, v, vdot, base) -> None:
        if self.count % self.every == 0:
            self.t_start, self.v_start = t, np.array(v, dtype=float)
        self.count += 1
        if self.count % self.every:
            return  # the arm is still inside this coupling step
        # The arm has run through [t_start, t_start + h] on the UAV's motion
        # at t_start; the UAV now follows over the same interval with the
        # arm's mean wrench there: the joints' mean acceleration over it is
        # exactly (v_end − v_start)/h. One 2 ms step's acceleration held
        # over h would hand the UAV h/(2 ms) times that step's impulse of
        # the servos' dither.
        h = self.coupling.step
        v_end = np.asarray(v) + np.asarray(vdot) * STEP
        mean_vdot = (v_end - self.v_start) / h
        payload = self.payloads[stage]
        wrench = self.arm.mount_wrench(q, v, mean_vdot, self._inertial(base), payload)
        self.rows["wrench"].append(wrench)
        if self.write_arm_inputs is not None:
            self.write_arm_inputs(self._arm_inputs(q, wrench, payload))
        others = self.coupling.input_values(self.t_start)
        if others:
            self.slave.set(others)
        self.slave.step(self.t_start, h)

    def _inertial(self, base) -> BaseMotion:
        """The UAV's motion for the wrench: its accelerations filtered."""
        motion = base.attitude  # the BaseMotion behind the state
        a = np.r_[motion.angular_acceleration, motion.linear_acceleration]
        if self.filtered is None:
            self.filtered = a
        self.filtered = self.filtered + self.alpha * (a - self.filtered)
        return BaseMotion(
            motion.orientation_xyzw,
            motion.angular_velocity,
            self.filtered[:3],
            self.filtered[3:],
        )

    def _arm_inputs(self, q, wrench, payload) -> np.ndarray:
        """The FMU's arm inputs, in :data:`ARM_INPUTS` order."""
        inputs = self.coupling.inputs
        values = {"wrench": wrench}
        if "payload_mass" in inputs:
            values["payload_mass"] = [payload.mass]
        if "payload_com" in inputs:
            rotation, origin = self.arm.tool_pose(q)
            values["payload_com"] = origin + rotation @ np.asarray(payload.com)
        return np.concatenate([values[k] for k in ARM_INPUTS if k in inputs])


def _check_names(slave: FmuSlave, coupling: UavCoupling) -> None:
    # every name before the first step: a typo found 30 s into a run is lost time
    slave.check(coupling.output_names)
    inputs = [n for ns in coupling.inputs.values() for n in ns]
    slave.check([*inputs, *coupling.constants, *coupling.tables], causality="input")


def _python_estimates(recording, arm: ArmModel, calibration, options: dict) -> dict:
    from estimator import OnlineEstimator

    est = OnlineEstimator(arm, calibration, **options).run(recording)
    return {
        "mass": np.array([e.mass for e in est]),
        "mass_std": np.array([e.mass_std for e in est]),
        "com": np.array([e.com for e in est]),
        "com_std": np.array([e.com_std for e in est]),
        "valid": np.array([float(e.valid) for e in est]),
        "settled": np.array([float(e.settled) for e in est]),
    }


def _fmu_estimates(
    recording, arm, calibration, options: dict, fmi_version: int
) -> dict:
    from .estimator_fmu import export_fmu

    nq = arm.nq
    names = [f"{g}[{j + 1}]" for g in ("q", "tau", "v", "a") for j in range(nq)]
    names += [f"base_quat[{j}]" for j in range(1, 5)]
    names += [f"base_{g}[{j}]" for g in ("omega", "domega", "acc") for j in (1, 2, 3)]
    outs = ["mass", "mass_std", *(f"com[{j}]" for j in (1, 2, 3))]
    outs += [*(f"com_std[{j}]" for j in (1, 2, 3)), "valid", "settled"]
    bases = recording.base_vectors()
    rows = []
    period = float(np.median(np.diff(recording.t))) if len(recording) > 1 else 0.02
    with tempfile.TemporaryDirectory(prefix="skyscale-est-") as tmp:
        path = Path(tmp) / "estimator.fmu"
        export_fmu(path, arm, calibration, fmi_version=fmi_version, **options)
        with FmuSlave(path, "estimator", start_time=float(recording.t[0])) as slave:
            for k in range(len(recording)):
                v, a = recording.velocity(k), recording.acceleration(k)
                values = np.concatenate(
                    [recording.q[k], recording.tau[k], v, a, bases[k]]
                )
                slave.set(names, values)
                slave.step(float(recording.t[k]), period)
                rows.append(slave.get(outs))
    out = np.array(rows)
    return {
        "mass": out[:, 0],
        "mass_std": out[:, 1],
        "com": out[:, 2:5],
        "com_std": out[:, 5:8],
        "valid": out[:, 8],
        "settled": out[:, 9],
    }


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
    arm = ArmModel.from_urdf() if arm is None else arm
    start = -scenario.settle
    with FmuSlave(uav.fmu, "uav", dict(uav.parameters), start_time=start) as slave:
        _check_names(slave, uav)
        provider = _UavProvider(scenario, uav, slave, arm)
        recording = simulate(scenario, arm, servo, seed, STEP, provider=provider)
    n = len(provider.rows["wrench"])  # the last read may have no step after it
    trajectory = {k: np.array(v[:n]) for k, v in provider.rows.items()}
    options = dict(estimator_options or {})
    if estimator == "python":
        estimates = _python_estimates(recording, arm, calibration, options)
    elif estimator == "fmu":
        estimates = _fmu_estimates(recording, arm, calibration, options, fmi_version)
    else:
        estimates = {}
    return CosimResult(recording, trajectory, estimates)
