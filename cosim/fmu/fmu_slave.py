"""One co-simulation FMU (FMI 2.0 or 3.0) driven by name: :class:`FmuSlave`.

A thin layer over fmpy for the master (:mod:`cosim.fmu.master`) and the
tests: variables are addressed by their FMI names (``"wrench[3]"``), each
read and written with the call its type needs, so a caller never handles
value references or the FMI version; every message the FMU logs is kept in
:attr:`FmuSlave.messages`.

Why the FMI 2.0 logger is one function for the whole process: the FMI 2
logger is variadic, which ctypes cannot receive, so fmpy formats the message
in a native proxy (``fmpy.logging.addLoggerProxy``) that forwards to *one*
process-wide Python function, the last one registered. A logger per instance
would leave that pointer dangling once its instance is gone, and the next FMU
to log, through any callbacks, would crash the process. So :func:`_log2` is
registered, lives as long as the module, and routes each message by the
instance's ``componentEnvironment`` (messages of instances it does not know,
fmpy's own default callbacks among them, are printed as fmpy prints them).
"""

from __future__ import annotations

import ctypes
import difflib
import itertools
import shutil
from collections.abc import Iterable, Mapping
from ctypes import byref, c_void_p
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


Names = str | Iterable[str]

#: (status, category, message) lists of the live FMI 2 instances, by key.
_ROUTES: dict[int, list[tuple[int, str, str]]] = {}
_KEYS = itertools.count(1)
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def _log2(environment, instance, status, category, message) -> None:
    sink = _ROUTES.get(environment or 0)
    text = message.decode("utf-8", "replace")
    if sink is None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else status
        print(f"[{label}] {instance.decode('utf-8', 'replace')}: {text}")
        return
    sink.append((int(status), category.decode("utf-8", "replace"), text))


_FMI2_CALLBACKS: list = []  # the callback structs, alive as long as the module


def _fmi2_callbacks(key: int):
    """An fmi2CallbackFunctions whose logger routes to ``_ROUTES[key]``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if not _FMI2_CALLBACKS:
        _FMI2_CALLBACKS.append(fmi2CallbackLoggerTYPE(_log2))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _FMI2_CALLBACKS[0]
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    callbacks.componentEnvironment = c_void_p(key)
    addLoggerProxy(byref(callbacks))
    return callbacks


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
    """An instantiated (and by default initialised) co-simulation FMU.

    Args:
        path: The ``.fmu`` file (FMI 2.0 or 3.0, with co-simulation).
        instance_name: The instance's name, in the FMU's log messages.
        start_values: Name → value set before initialisation: parameters and
            the inputs' first values, in the FMU's units.
        start_time: Time of the first communication point [s].
        initialize: False leaves the instance instantiated: set values, then
            call :meth:`initialize`.

    Attributes:
        messages: (status, category, text) of every message the instance
            logged, in order (status 0 OK … 4 Fatal).
        fmu: The fmpy slave, for the calls this class does not wrap (FMU
            state get, set and serialisation).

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
        initialize: bool = True,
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
        self.messages: list[tuple[int, str, str]] = []
        self._do_step = None  # fmi2DoStep, bound at the first step
        self._key = next(_KEYS)
        self._dir = extract(self.path)
        self.time = float(start_time)
        try:
            kw = {
                "unzipDirectory": self._dir,
                "modelIdentifier": md.coSimulation.modelIdentifier,
                "instanceName": instance_name,
            }
            if self.fmi_version == 2:
                slave = FMU2Slave(guid=md.guid, **kw)
                _ROUTES[self._key] = self.messages
                slave.instantiate(callbacks=_fmi2_callbacks(self._key))
            else:
                slave = FMU3Slave(guid=md.instantiationToken, **kw)
                slave.instantiate(logMessage=self._log3)
            self._slave = slave
            if initialize:
                self.initialize(start_values)
            else:
                self._set_all(start_values or {})
        except BaseException:
            self.close()
            raise

    def _log3(self, environment, status, category, message) -> None:
        text = message.decode("utf-8", "replace")
        self.messages.append((int(status), category.decode("utf-8", "replace"), text))

    @property
    def fmu(self):
        """The fmpy slave (FMU2Slave or FMU3Slave)."""
        return self._slave

    def _call(self, what: str, function, *args):
        """Call fmpy; its FMICallException becomes an FmuError with the log."""
        try:
            return function(*args)
        except Exception as exc:  # fmpy's FMICallException
            said = f": {self.messages[-1][2]}" if self.messages else ""
            raise FmuError(f"{self.path}: {what} failed ({exc}){said}") from exc

    def initialize(self, start_values: Mapping[str, float] | None = None) -> None:
        """Set ``start_values``, then enter and exit initialisation mode."""
        slave = self._slave
        if self.fmi_version == 2:
            self._call("setupExperiment", slave.setupExperiment, None, self.time)
            self._set_all(start_values or {})
            self._call("enterInitializationMode", slave.enterInitializationMode)
        else:
            self._set_all(start_values or {})
            self._call(
                "enterInitializationMode",
                slave.enterInitializationMode,
                None,
                self.time,
            )
        self._call("exitInitializationMode", slave.exitInitializationMode)

    def reset(self) -> None:
        """Back to the instantiated state, start values restored (FMI reset)."""
        self._call("reset", self._slave.reset)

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

    def set(
        self, names: str | Iterable[str] | Mapping[str, float], values=None
    ) -> None:
        """Set variables by name; ``values`` one per name (a scalar for a
        name), or one mapping name → value."""
        if isinstance(names, Mapping):
            names, values = list(names), list(names.values())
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
                setter, data = (s.setReal if v2 else s.setFloat64), map(float, vals)
            elif kind == "integer":
                setter, data = (s.setInteger if v2 else s.setInt32), map(round, vals)
            else:
                setter, data = s.setBoolean, map(bool, vals)
            self._call(f"setting {names}", setter, refs, list(data))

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

    def _real_call(self, names: Names, setting: bool):
        """The raw FMI get/set of Real variables, on buffers built once.

        A fresh ctypes prototype over the binary's function, so fmpy's own
        bound copy (and its argument types) stays as it was.
        """
        names = [names] if isinstance(names, str) else list(names)
        refs = []
        for name in names:
            vr, kind, _ = self._lookup(name)
            if kind != "real":
                raise FmuVariableError(self.path, name, "is not a Real/Float64")
            refs.append(vr)
        refs_array = np.array(refs, dtype=np.uint32)
        values = np.zeros(len(refs))
        kind = "Set" if setting else "Get"
        kind += "Real" if self.fmi_version == 2 else "Float64"
        sizes = (ctypes.c_size_t,) * (1 if self.fmi_version == 2 else 2)
        proto = ctypes.CFUNCTYPE(
            ctypes.c_int,
            ctypes.c_void_p,
            ctypes.c_void_p,
            sizes[0],
            ctypes.c_void_p,
            *sizes[1:],
        )
        function = proto((f"fmi{self.fmi_version}{kind}", self._slave.dll))
        # raw addresses, converted once (a ctypes view converts at every
        # call); the closure keeps both arrays alive
        args = [self._slave.component, refs_array.ctypes.data, len(refs)]
        args += [values.ctypes.data] + [len(refs)] * (len(sizes) - 1)

        def call(_keep=(refs_array, values)) -> None:
            status = function(*args)
            if status > 1:
                said = f": {self.messages[-1][2]}" if self.messages else ""
                what = "setting" if setting else "getting"
                raise FmuError(
                    f"{self.path}: {what} {names} failed with status {status}{said}"
                )

        return values, call

    def reader(self, names: Names):
        """A callable returning the named variables' values (a new array).

        For a loop that reads the same variables every step: where they are
        all Real the value references and buffers are built once and each
        call is one FMI get, without fmpy's per-call conversions (about 1 µs
        against 9); otherwise it is :meth:`get`.
        """
        names = [names] if isinstance(names, str) else list(names)
        if not self._all_real(names):
            return lambda: self.get(names)
        values, call = self._real_call(names, setting=False)

        def read() -> np.ndarray:
            call()
            return values.copy()

        return read

    def writer(self, names: Names):
        """A callable setting the named variables from an array (one value
        per name), the fast way where they are all Real (as :meth:`reader`)."""
        names = [names] if isinstance(names, str) else list(names)
        if not self._all_real(names):
            return lambda data: self.set(names, data)
        values, call = self._real_call(names, setting=True)

        def write(data) -> None:
            values[:] = data
            call()

        return write

    def _all_real(self, names: list[str]) -> bool:
        return all(self._lookup(name)[1] == "real" for name in names)

    def step(self, t: float, h: float) -> int:
        """One communication step from ``t`` to ``t + h`` [s].

        Returns:
            The FMU's status: 0 OK, 1 Warning (results usable; the reason is
            in :attr:`messages`).

        Raises:
            FmuError: The FMU refused the step (with its last message).
        """
        s = self._slave
        if self.fmi_version == 2:
            # the raw call, bound once: fmpy's doStep drops the status (a
            # Warning), and its wrapper costs more than the step of a small FMU
            if self._do_step is None:
                proto = ctypes.CFUNCTYPE(
                    ctypes.c_int,
                    ctypes.c_void_p,
                    ctypes.c_double,
                    ctypes.c_double,
                    ctypes.c_int,
                )
                self._do_step = proto(("fmi2DoStep", s.dll))
            status = self._do_step(s.component, t, h, 1)
            if status > 1:
                said = f": {self.messages[-1][2]}" if self.messages else ""
                raise FmuError(
                    f"{self.path}: doStep({t}, {h}) failed with status {status}{said}"
                )
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64

            flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
            last = fmi3Float64()
            status = self._call(
                f"doStep({t}, {h})",
                s.fmi3DoStep,
                s.component,
                t,
                h,
                True,
                *(byref(f) for f in flags),
                byref(last),
            )
            if flags[1].value:
                raise FmuError(f"{self.path}: doStep({t}, {h}) asked to terminate")
        self.time = t + h
        return int(status)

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
        _ROUTES.pop(self._key, None)
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self) -> FmuSlave:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
