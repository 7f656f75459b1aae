"""An FMU instance through fmpy for the tests, by variable name, with its log.

Both FMI 2.0 and 3.0 co-simulation; every message the FMU logs is kept in
``messages`` as (status, category, text), and every call's status is
returned (fmpy raises on a status above Warning: that is re-raised as
:class:`fmpy.fmi1.FMICallException` with the status).
"""

from __future__ import annotations

import shutil
from ctypes import byref

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3LogMessageCallback
from fmpy.logging import addLoggerProxy

__all__ = ["FMICallException", "Instance"]


class Instance:
    """One instance of an FMU file (``version`` read from its description)."""

    def __init__(self, path, name: str = "test", unzipped: str | None = None):
        self.md = read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self._owned = unzipped is None
        self.dir = extract(str(path)) if unzipped is None else unzipped
        self.messages: list[tuple[int, str, str]] = []
        kwargs = dict(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if self.version == 2:
            self.fmu = FMU2Slave(**kwargs)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(cb))
            self._callbacks = cb
            self.fmu.instantiate(callbacks=cb)
        else:
            self.fmu = FMU3Slave(**kwargs)
            self._callback = fmi3LogMessageCallback(self._log3)
            self.fmu.instantiate(logMessage=self._callback)

    def _log2(self, env, instance, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def _log3(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    # ------------------------------------------------------------- calls
    def initialize(self, start_time: float = 0.0, **values) -> None:
        """Set values (before initialisation), then enter and exit it."""
        self.set(values)
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)
        self.fmu.exitInitializationMode()

    def set(self, values: dict) -> None:
        """Set variables by name (values of any of the FMU's types)."""
        for kind in ("Real", "Float64", "Integer", "Int32", "Boolean"):
            names = [n for n in values if self.types[n] == kind]
            if not names:
                continue
            refs = [self.vr[n] for n in names]
            data = [values[n] for n in names]
            if kind in ("Real", "Float64"):
                setter = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
                setter(refs, [float(x) for x in data])
            elif kind in ("Integer", "Int32"):
                setter = self.fmu.setInteger if self.version == 2 else self.fmu.setInt32
                setter(refs, [int(x) for x in data])
            else:
                self.fmu.setBoolean(refs, [bool(x) for x in data])

    def get(self, names) -> np.ndarray:
        """Values of the named variables, as floats, in order."""
        out = []
        for name in names:
            kind, ref = self.types[name], [self.vr[name]]
            if kind in ("Real", "Float64"):
                getter = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
            elif kind in ("Integer", "Int32"):
                getter = self.fmu.getInteger if self.version == 2 else self.fmu.getInt32
            else:
                getter = self.fmu.getBoolean
            out.append(float(getter(ref)[0]))
        return np.array(out)

    def step(self, t: float, h: float) -> int:
        """doStep(t, h); the status (0 OK, 1 Warning)."""
        if self.version == 2:
            return int(self.fmu.fmi2DoStep(self.fmu.component, t, h, True))
        flags = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean()]
        last = fmi3Float64()
        status = self.fmu.fmi3DoStep(
            self.fmu.component, t, h, True, *(byref(f) for f in flags), byref(last)
        )
        return int(status)

    def close(self) -> None:
        """Terminate if possible, free the instance, remove the unzipped files."""
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        if self._owned:
            shutil.rmtree(self.dir, ignore_errors=True)
