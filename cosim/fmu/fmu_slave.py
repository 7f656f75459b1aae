"""One co-simulation FMU (FMI 2.0 or 3.0) driven by name: :class:`FmuSlave`.

A thin layer over fmpy for the master (:mod:`cosim.fmu.master`): variables
are addressed by their FMI names (``"wrench[3]"``), each read and written
with the call its type needs, so a caller never handles value references or
the FMI version.
"""

from __future__ import annotations

import difflib
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ..exceptions import FmuError

#: fmpy's type names → the kind of call that reads and writes them.
_KIND = {
    "Real": "real",
    "Float64": "real",
    "Float32": "real",
    "Integer": "integer",
    "Enumeration": "integer",
    "Int8": "integer",
    "UInt8": "integer",
    "Int16": "integer",
    "UInt16": "integer",
    "Int32": "integer",
    "UInt32": "integer",
    "Int64": "integer",
    "UInt64": "integer",
    "Boolean": "boolean",
}


class FmuVariableError(FmuError, LookupError):
    """A variable name the FMU does not have, or cannot take a value for.

    Attributes:
        fmu: The FMU's path.
        name: The offending name.
        close: Names of the FMU that are spelt alike (possibly empty).
    """

    def __init__(self, fmu: str, name: str, reason: str, close=()) -> None:
        self.fmu = fmu
        self.name = name
        self.close = tuple(close)
        hint = f"; did you mean {', '.join(self.close)}?" if self.close else ""
        super().__init__(f"{fmu}: variable {name!r} {reason}{hint}")

    def __str__(self) -> str:  # LookupError would quote the whole message
        return str(self.args[0])


class FmuSlave:
    """An instantiated and initialised co-simulation FMU.

    Args:
        path: The ``.fmu`` file (FMI 2.0 or 3.0, with co-simulation).
        instance_name: The instance's name, in the FMU's log messages.
        start_values: Name → value set before initialisation: parameters and
            the inputs' first values, in the FMU's units.
        start_time: Time of the first communication point [s].

    Use as a context manager, or call :meth:`close`; the FMU's files are
    extracted to a temporary folder that :meth:`close` removes.

    Raises:
        FmuError: Not an FMU, no co-simulation, an FMI version other than
            2 or 3.
        FmuVariableError: A start value for a name the FMU does not have.
    """

    def __init__(
        self,
        path: str | Path,
        instance_name: str = "instance",
        start_values: Mapping[str, float] | None = None,
        start_time: float = 0.0,
    ) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        self.path = str(path)
        try:
            md = read_model_description(self.path)
        except Exception as exc:  # fmpy raises bare Exceptions for bad files
            raise FmuError(f"{self.path}: not a readable FMU ({exc})") from exc
        if md.coSimulation is None:
            raise FmuError(f"{self.path}: has no co-simulation interface")
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        if self.fmi_version not in (2, 3):
            raise FmuError(f"{self.path}: FMI {md.fmiVersion} (need 2.0 or 3.0)")
        self.model_description = md
        #: name → (value reference, kind, causality)
        self.variables = {
            v.name: (v.valueReference, _KIND.get(v.type, "other"), v.causality)
            for v in md.modelVariables
        }
        self._slave = None
        self._dir = extract(self.path)
        try:
            kw = {
                "unzipDirectory": self._dir,
                "modelIdentifier": md.coSimulation.modelIdentifier,
                "instanceName": instance_name,
            }
            if self.fmi_version == 2:
                slave = FMU2Slave(guid=md.guid, **kw)
            else:
                slave = FMU3Slave(guid=md.instantiationToken, **kw)
            slave.instantiate()
            self._slave = slave
            self.time = float(start_time)
            if self.fmi_version == 2:
                slave.setupExperiment(startTime=self.time)
                self._set_all(start_values or {})
                slave.enterInitializationMode()
            else:
                self._set_all(start_values or {})
                slave.enterInitializationMode(startTime=self.time)
            slave.exitInitializationMode()
        except BaseException:
            self.close()
            raise

    # -- names ---------------------------------------------------------------

    def _lookup(self, name: str) -> tuple[int, str, str]:
        try:
            return self.variables[name]
        except KeyError:
            close = difflib.get_close_matches(str(name), self.variables, n=4)
            raise FmuVariableError(
                self.path, str(name), "does not exist", close
            ) from None

    def check(self, names: Iterable[str], causality: str | None = None) -> None:
        """Raise :class:`FmuVariableError` unless every name exists (with
        ``causality``, e.g. ``"input"``, if given)."""
        for name in names:
            _, _, found = self._lookup(name)
            if causality is not None and found != causality:
                close = [n for n, v in self.variables.items() if v[2] == causality]
                close = difflib.get_close_matches(str(name), close, n=4)
                raise FmuVariableError(
                    self.path, name, f"is an {found}, not an {causality}", close
                )

    # -- values --------------------------------------------------------------

    def _set_all(self, values: Mapping[str, float]) -> None:
        if values:
            self.set(list(values), list(values.values()))

    def set(self, names: str | Iterable[str], values) -> None:
        """Set variables by name; ``values`` one per name (a scalar for a name)."""
        names = [names] if isinstance(names, str) else list(names)
        values = np.atleast_1d(np.asarray(values, dtype=float))
        if len(values) != len(names):
            raise FmuError(
                f"{self.path}: {len(values)} values for {len(names)} variables"
            )
        groups: dict[str, tuple[list, list]] = {}
        for name, value in zip(names, values, strict=True):
            vr, kind, _ = self._lookup(name)
            if kind == "other":
                raise FmuVariableError(self.path, name, "is not numeric or Boolean")
            refs, vals = groups.setdefault(kind, ([], []))
            refs.append(vr)
            vals.append(value)
        s, v2 = self._slave, self.fmi_version == 2
        for kind, (refs, vals) in groups.items():
            if kind == "real":
                (s.setReal if v2 else s.setFloat64)(refs, [float(x) for x in vals])
            elif kind == "integer":
                ints = [round(x) for x in vals]
                (s.setInteger if v2 else s.setInt32)(refs, ints)
            else:
                s.setBoolean(refs, [bool(x) for x in vals])

    def get(self, names: str | Iterable[str]) -> np.ndarray:
        """Values of variables by name, as floats (Booleans 0 or 1)."""
        names = [names] if isinstance(names, str) else list(names)
        out = np.empty(len(names))
        groups: dict[str, tuple[list, list]] = {}
        for k, name in enumerate(names):
            vr, kind, _ = self._lookup(name)
            if kind == "other":
                raise FmuVariableError(self.path, name, "is not numeric or Boolean")
            refs, slots = groups.setdefault(kind, ([], []))
            refs.append(vr)
            slots.append(k)
        s, v2 = self._slave, self.fmi_version == 2
        for kind, (refs, slots) in groups.items():
            if kind == "real":
                values = (s.getReal if v2 else s.getFloat64)(refs)
            elif kind == "integer":
                values = (s.getInteger if v2 else s.getInt32)(refs)
            else:
                values = s.getBoolean(refs)
            out[slots] = np.asarray(values, dtype=float)
        return out

    def step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h`` [s].

        Raises:
            FmuError: The FMU refused the step (its message is in its log).
        """
        try:
            result = self._slave.doStep(
                currentCommunicationPoint=t, communicationStepSize=h
            )
        except Exception as exc:  # fmpy's FMICallException
            raise FmuError(f"{self.path}: doStep({t}, {h}) failed ({exc})") from exc
        if self.fmi_version == 3 and result is not None and result[0]:
            raise FmuError(f"{self.path}: doStep({t}, {h}) asked to terminate")
        self.time = t + h

    def close(self) -> None:
        """Terminate and free the instance, remove its extracted files."""
        slave, self._slave = self._slave, None
        if slave is not None:
            try:
                slave.terminate()
            except Exception:  # freeing the instance matters more than why
                pass
            finally:
                slave.freeInstance()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self) -> FmuSlave:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
