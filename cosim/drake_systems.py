"""FMUs as Drake systems: :class:`FmuSystem`, and the estimator as one.

:class:`FmuSystem` wraps any co-simulation FMU (FMI 2.0 or 3.0, through
:class:`~cosim.fmu.fmu_slave.FmuSlave`) as a Drake ``LeafSystem``: one
vector input port per named group of FMU inputs, one vector output port per
named group of outputs, and a periodic discrete update at the FMU's step
``h``. The update at ``t_n = n h`` sets the inputs as the ports read them at
``t_n``, runs ``doStep(t_n, h)`` and stores the outputs: like any discrete
system, what the output ports show over ``(t_n, t_{n+1}]`` is the FMU at
``t_n + h``.

The FMU instance lives in the system, not in the Drake context: one
simulation at a time, forwards from the start (a Simulator that clones or
rewinds contexts would not rewind the FMU). :meth:`FmuSystem.close` frees
it.

:class:`EstimatorSystem` is the online estimator as such a system: the FMU
that :func:`~cosim.fmu.export_fmu` exports, with ports ``q``, ``tau``,
``v``, ``a``, ``base`` (13: quaternion x, y, z, w; ω and α in the mount
frame; the acceleration in the world frame, gravity excluded) and
``estimate`` (mass [kg], mass_std, com (3) [m, tool frame], com_std (3),
valid, settled, the mass determined at this step: not held),
``mount_wrench`` (6) and ``total`` (mass, CoM (3) in the mount frame).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

from pydrake.systems.framework import BasicVector, LeafSystem

from dynamics import ArmModel

from .fmu.fmu_slave import FmuSlave


class FmuSystem(LeafSystem):
    """A co-simulation FMU as a Drake system with named vector ports.

    Periodic (the default): the update at Drake time ``offset + n h`` runs
    ``doStep(start_time + n h, h)``. ``offset`` sets when, in a diagram,
    the FMU steps relative to other systems' updates at the same period
    (:mod:`cosim.drake_loop` steps the UAV half an arm step after the arm,
    so that it sees the arm's newest wrench, as the master does).

    Clocked (``clock=True``): an extra input port ``clock`` (2: a sample
    counter, the sample's time t [s]); the updates every ``step`` only poll
    it, and each new counter value (0: none yet) runs one
    ``doStep(t, t − t_last)`` (0 at the first): for an FMU that steps once
    per sample of an aperiodic source, such as the estimator per servo read.

    Args:
        path: The ``.fmu`` file.
        inputs: Port name → the FMU input names it carries, in order.
        outputs: Port name → the FMU output names it carries, in order.
        step: The FMU's communication step (clocked: the polling period) and
            the update period [s], > 0.
        start_values: FMU name → value set before its initialisation.
        start_time: The FMU's time at its first update [s].
        offset: Drake time of the first update [s], ≥ 0.
        clock: Clocked (above).

    Raises:
        FmuError, FmuVariableError: As :class:`FmuSlave` (a name the FMU
            does not have is named, with close ones).
    """

    def __init__(
        self,
        path: str | Path,
        inputs: Mapping[str, Sequence[str]],
        outputs: Mapping[str, Sequence[str]],
        step: float,
        start_values: Mapping[str, float] | None = None,
        start_time: float = 0.0,
        *,
        offset: float = 0.0,
        clock: bool = False,
    ) -> None:
        super().__init__()
        if not step > 0:
            raise ValueError(f"step {step!r} [s] must be > 0")
        if not offset >= 0:
            raise ValueError(f"offset {offset!r} [s] must be >= 0")
        self.step, self.offset, self.start_time = float(step), float(offset), start_time
        self.slave = FmuSlave(path, "drake", start_values, start_time=start_time)
        self.slave.check([n for ns in inputs.values() for n in ns], "input")
        self.slave.check([n for ns in outputs.values() for n in ns])
        self._clock = self.DeclareVectorInputPort("clock", 2) if clock else None
        self._last: tuple[float, float | None] = (0.0, None)  # counter, t [s]
        self._inputs = [
            (self.DeclareVectorInputPort(name, len(names)), self.slave.writer(names))
            for name, names in inputs.items()
        ]
        self._outputs = []
        for name, names in outputs.items():
            read = self.slave.reader(names)
            index = self.DeclareDiscreteState(BasicVector(read()))
            self.DeclareStateOutputPort(name, index)
            self._outputs.append((index, read))
        self.DeclarePeriodicDiscreteUpdateEvent(self.step, self.offset, self._update)

    def _communication(self, context) -> tuple[float, float] | None:
        """This update's (t, h), or None where a clocked FMU has no new sample."""
        if self._clock is None:
            n = round((context.get_time() - self.offset) / self.step)
            return self.start_time + n * self.step, self.step
        counter, t = self._clock.Eval(context)
        if counter == self._last[0]:
            return None
        h = 0.0 if self._last[1] is None else t - self._last[1]
        self._last = (counter, t)
        return t, h

    def _update(self, context, state) -> None:
        communication = self._communication(context)
        if communication is None:
            return
        for port, write in self._inputs:
            write(port.Eval(context))
        self.slave.step(*communication)
        for index, read in self._outputs:
            state.get_mutable_vector(index).SetFromVector(read())

    def close(self) -> None:
        """Free the FMU instance (the system cannot step after this)."""
        self.slave.close()


def _names(group: str, n: int) -> list[str]:
    return [f"{group}[{i}]" for i in range(1, n + 1)]


class EstimatorSystem(FmuSystem):
    """The online estimator's exported FMU as a Drake system (module doc).

    Args:
        arm: The arm (default: the paper's).
        calibration, **options: As for :func:`~cosim.fmu.export_fmu`.
        period: The servo read period [s] (the update period; clocked:
            the polling period).
        fmi_version: 2 or 3.
        start_time, offset, clock: As :class:`FmuSystem` (clocked: one
            estimator update per new read on the ``clock`` port).
    """

    def __init__(
        self,
        arm: ArmModel | None = None,
        calibration=None,
        *,
        period: float = 0.02,
        fmi_version: int = 2,
        start_time: float = 0.0,
        offset: float = 0.0,
        clock: bool = False,
        **options,
    ) -> None:
        from .fmu.estimator_fmu import export_fmu

        arm = ArmModel.from_urdf() if arm is None else arm
        nq = arm.nq
        self._folder = tempfile.TemporaryDirectory(prefix="skyscale-drake-")
        path = export_fmu(
            Path(self._folder.name) / "estimator.fmu",
            arm,
            calibration,
            fmi_version=fmi_version,
            **options,
        )
        base = _names("base_quat", 4)
        base += [n for g in ("omega", "domega", "acc") for n in _names(f"base_{g}", 3)]
        inputs = {g: _names(g, nq) for g in ("q", "tau", "v", "a")} | {"base": base}
        outputs = {
            "estimate": [
                "mass",
                "mass_std",
                *_names("com", 3),
                *_names("com_std", 3),
                "valid",
                "settled",
                "identifiable[1]",
            ],
            "mount_wrench": _names("mount_wrench", 6),
            "total": ["total_mass", *_names("total_com", 3)],
        }
        super().__init__(
            path,
            inputs,
            outputs,
            period,
            start_time=start_time,
            offset=offset,
            clock=clock,
        )

    def close(self) -> None:
        """Free the FMU and its folder."""
        super().close()
        self._folder.cleanup()
