"""The closed loop as one Drake Diagram: the UAV FMU, the arm, the estimator.

:func:`run_diagram` runs what :func:`cosim.fmu.master.run_cosimulation`
runs (with ``estimator="fmu"``), as three systems of one ``Diagram`` under
one Drake ``Simulator``:

* :class:`ArmSystem`: the arm, its servos and the bus
  (:class:`~cosim.simulation.ArmSimulation`) with the master's coupling
  logic (:class:`~cosim.fmu.master.UavLink`), two updates every arm step
  (2 ms); input ports ``uav`` (the UAV's outputs) and, with an estimator,
  ``estimate`` (kept per read, and fed forward if asked); output ports ``to_uav`` (the
  UAV's inputs) and the last read: ``clock`` (its counter and time),
  ``q``, ``tau``, ``v``, ``a``, ``base``;
* the UAV: :class:`~cosim.drake_systems.FmuSystem` at the coupling step h;
* the estimator: :class:`~cosim.drake_systems.EstimatorSystem`, clocked by
  the arm's reads.

The Drake clock is the scenario's shifted by the settling time (Drake's
periodic events start at 0; the scenario's at ``−settle``). Discrete
updates due at one time all see the state before any of them, so the
order the master imposes is set by offsets within each 2 ms arm step
(δ = 2 ms): the arm steps at ``n·δ`` on the UAV's motion at the coupling
step's start; the estimator answers that step's read at ``n·δ + δ/4``; the
arm hands the link its step (and keeps the estimate, fed forward if
asked) at ``n·δ + δ/2``; the UAV steps over [t, t + h] at ``h − δ/4``
past each coupling start, after the arm's last step of the interval and
before its next. So the Diagram exchanges exactly what the master
exchanges, in the same order, and gives the same numbers
(``tests/test_drake_loop.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem

from dynamics import ArmModel

from .drake_systems import EstimatorSystem, FmuSystem
from .exceptions import ScenarioError
from .fmu.loop_estimator import Kept, sample_inputs
from .fmu.master import FEED_FORWARDS, CosimResult, UavLink
from .fmu.uav_coupling import UavCoupling
from .scenario import Scenario
from .simulation import STEP, ArmSimulation

#: The read's ports of :class:`ArmSystem`, with their sizes (nq: joints).
READ_PORTS = ("clock", "q", "tau", "v", "a", "base")


class ArmSystem(LeafSystem):
    """The arm, servos and bus with the master's coupling, as a Drake system.

    See the module doc for the ports. The simulation lives in the system,
    not in the context: one run, forwards from the start.

    Args:
        scenario: The scenario (its ``settle`` shifts the clock: module doc).
        coupling: The UAV coupling (:class:`UavCoupling`).
        arm: The arm. servo: Its servos (as :func:`~cosim.simulation.simulate`).
        seed: Seed of the servo noise and read timing.
        feed_forward: As :func:`~cosim.fmu.master.run_cosimulation`.
        kept: Where the estimates are kept and the feed-forward taken from
            (:class:`~cosim.fmu.loop_estimator.Kept`); needed for
            ``"estimate"`` and ``"valid"``, read from the ``estimate`` port.
    """

    def __init__(
        self,
        scenario: Scenario,
        coupling: UavCoupling,
        arm: ArmModel,
        servo: Sequence | None = None,
        seed: int = 0,
        feed_forward: str = "true",
        kept: Kept | None = None,
    ) -> None:
        super().__init__()
        self.kept = kept
        self._pending = False  # a read awaits its estimate
        self.run = ArmSimulation(scenario, arm, servo, seed, STEP, on_read=self._read)
        self.link = UavLink(scenario, coupling, self.run, kept, feed_forward)
        self._base = None
        self._uav = self.DeclareVectorInputPort("uav", len(coupling.output_names))
        self._estimate = (
            None if kept is None else self.DeclareVectorInputPort("estimate", 11)
        )
        sizes = dict(zip(READ_PORTS, (2, *(arm.nq,) * 4, 13), strict=True))
        self._states = {}
        for name, size in (("to_uav", len(self.link.input_names)), *sizes.items()):
            self._states[name] = self.DeclareDiscreteState(BasicVector(np.zeros(size)))
            self.DeclareStateOutputPort(name, self._states[name])
        self._read_row: np.ndarray | None = None
        self._count = 0
        self._stepped: tuple | None = None  # what the last step hands the link
        self.DeclarePeriodicDiscreteUpdateEvent(STEP, 0.0, self._step)
        self.DeclarePeriodicDiscreteUpdateEvent(STEP, STEP / 2, self._couple)

    def _read(self, reads) -> None:
        if self._read_row is not None:
            raise ScenarioError(
                "servo.read_jitter",
                None,
                "two reads completed in one arm step: the Diagram hands the "
                "estimator one per step",
            )
        self._count += 1
        t, inputs = sample_inputs(reads)
        self._read_row = np.r_[self._count, t, inputs]

    def _step(self, context, state) -> None:
        if self.run.done:
            return
        run, link = self.run, self.link
        t, k = run.t, run.stage
        if link.at_coupling:
            self._base = link.motion(t, self._uav.Eval(context))
        self._stepped = (t, k, *run.advance(self._base), self._base)
        if self._read_row is not None:
            row, k = self._read_row, 0
            for name in READ_PORTS:
                vector = state.get_mutable_vector(self._states[name])
                size = vector.size()
                vector.SetFromVector(row[k : k + size])
                k += size
            self._read_row = None
            self._pending = self._estimate is not None

    def _couple(self, context, state) -> None:
        if self._stepped is None:
            return
        if self._pending:  # the estimator has answered the step's read
            e = self._estimate.Eval(context)
            self.kept.keep(
                e[0], e[1], e[2:5], e[5:8], bool(e[8]), bool(e[9]), bool(e[10])
            )
            self._pending = False
        inputs = self.link.after_step(*self._stepped)
        self._stepped = None
        if inputs is not None:
            state.get_mutable_vector(self._states["to_uav"]).SetFromVector(inputs)

    @property
    def end_time(self) -> float:
        """Drake time [s] of the last arm update."""
        return self.run.n_steps * STEP


@dataclass
class LoopDiagram:
    """The built Diagram and its systems (:func:`closed_loop_diagram`)."""

    diagram: Diagram
    arm: ArmSystem
    uav: FmuSystem
    estimator: EstimatorSystem | None

    def close(self) -> None:
        """Free the FMUs."""
        self.uav.close()
        if self.estimator is not None:
            self.estimator.close()


def closed_loop_diagram(
    scenario: Scenario,
    uav: UavCoupling | None = None,
    *,
    arm: ArmModel | None = None,
    servo: Sequence | None = None,
    estimator: bool = True,
    calibration=None,
    estimator_options: dict | None = None,
    fmi_version: int = 2,
    seed: int = 0,
    feed_forward: str = "true",
) -> LoopDiagram:
    """The closed loop's Diagram (module doc); arguments as
    :func:`~cosim.fmu.master.run_cosimulation` (``estimator``: the exported
    estimator FMU in the loop or not).

    Raises:
        ScenarioError: As :func:`~cosim.fmu.master.run_cosimulation`.
        FmuError: An FMU cannot be loaded or lacks a mapped variable.
    """
    uav = scenario.uav if uav is None else uav
    if not isinstance(uav, UavCoupling):
        raise ScenarioError("uav", uav, "needs a UavCoupling (the scenario has none)")
    if feed_forward not in FEED_FORWARDS:
        reason = f"must be one of {', '.join(FEED_FORWARDS)}"
        raise ScenarioError("feed_forward", feed_forward, reason)
    if feed_forward in ("estimate", "valid") and not estimator:
        raise ScenarioError("feed_forward", feed_forward, "needs an estimator")
    arm = ArmModel.from_urdf() if arm is None else arm
    builder = DiagramBuilder()
    estimator_system = kept = None
    if estimator:
        estimator_system = builder.AddSystem(
            EstimatorSystem(
                arm,
                calibration,
                period=STEP,
                fmi_version=fmi_version,
                offset=STEP / 4,
                clock=True,
                **dict(estimator_options or {}),
            )
        )
        kept = Kept(float(estimator_system.slave.get(["valid_std"])[0]))
    arm_system = builder.AddSystem(
        ArmSystem(scenario, uav, arm, servo, seed, feed_forward, kept)
    )
    names = arm_system.link.input_names
    h = uav.step
    uav_system = builder.AddSystem(
        FmuSystem(
            uav.fmu,
            {"from_arm": names} if names else {},
            {"outputs": uav.output_names},
            h,
            dict(uav.parameters),
            start_time=-scenario.settle,
            offset=h - STEP / 4,
        )
    )
    builder.Connect(uav_system.GetOutputPort("outputs"), arm_system.GetInputPort("uav"))
    if names:
        builder.Connect(
            arm_system.GetOutputPort("to_uav"), uav_system.GetInputPort("from_arm")
        )
    if estimator_system is not None:
        for name in READ_PORTS:
            builder.Connect(
                arm_system.GetOutputPort(name), estimator_system.GetInputPort(name)
            )
        builder.Connect(
            estimator_system.GetOutputPort("estimate"),
            arm_system.GetInputPort("estimate"),
        )
    return LoopDiagram(builder.Build(), arm_system, uav_system, estimator_system)


def run_diagram(scenario: Scenario, uav: UavCoupling | None = None, **options):
    """Build the closed loop's Diagram (:func:`closed_loop_diagram`, same
    arguments), simulate it to the scenario's end and return what
    :func:`~cosim.fmu.master.run_cosimulation` returns (a
    :class:`~cosim.fmu.master.CosimResult`)."""
    loop = closed_loop_diagram(scenario, uav, **options)
    try:
        simulator = Simulator(loop.diagram)
        simulator.Initialize()
        # past the last arm step and its coupling
        simulator.AdvanceTo(loop.arm.end_time + 0.75 * STEP)
    finally:
        loop.close()
    arm = loop.arm
    estimates = {} if arm.kept is None else arm.kept.arrays()
    return CosimResult(arm.run.recording(), arm.link.trajectory(), estimates)
