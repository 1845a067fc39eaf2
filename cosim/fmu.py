"""A Pythonic layer over FMPy's raw FMI 2.0 co-simulation calls (``fmpy.fmi2.FMU2Slave``).

Raw calls raise :class:`fmpy.fmi1.FMICallException` ``(function, status)``; this
layer adds names: values are set and read by variable name, unknown names and
wrong types raise :class:`UnknownVariableError`, and every message the FMU logs is
kept with its status in :attr:`FmuUnit.messages`.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2ValueReference, calloc,
                       free)

__all__ = ["FmuUnit", "UnknownVariableError", "FMICallException", "STATUS"]

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class UnknownVariableError(KeyError):
    """A variable name that the FMU does not declare (or of the wrong kind)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class FmuUnit:
    """One instance of an FMI 2.0 co-simulation FMU.

    Call order: construct (instantiate), :meth:`set` parameters and start
    values, :meth:`initialize` (setup experiment, enter and exit initialisation
    mode), then :meth:`set` inputs / :meth:`get` outputs / :meth:`step`, and
    finally :meth:`close` (terminate and free; also on errors, via ``with``).

    Parameters
    ----------
    path : path of the ``.fmu``
    instance_name : str
    logging_on : bool
        FMI debug logging. Errors reach :attr:`messages` either way.
    model_description : optional
        The FMU's parsed model description, if the caller has it already.
    """

    def __init__(self, path, instance_name: str, logging_on: bool = False, unzip_dir=None,
                 model_description=None) -> None:
        self.path = Path(path)
        self.name = instance_name
        self.md = read_model_description(str(self.path)) if model_description is None else model_description
        if self.md.coSimulation is None:
            raise ValueError(f"{self.path} is not a co-simulation FMU")
        self._own_dir = unzip_dir is None
        self.unzip_dir = extract(str(self.path)) if unzip_dir is None else str(unzip_dir)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self._instantiated = False
        try:
            self.fmu.instantiate(loggingOn=logging_on, callbacks=self._callbacks)
            self._instantiated = True
        except Exception:
            self._cleanup_dir()
            raise
        self.time: float | None = None

    # --------------------------------------------------------------- logging
    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS[status] if 0 <= status < len(STATUS) else str(status),
                              (category or b"").decode(errors="replace"),
                              (message or b"").decode(errors="replace")))

    def errors(self) -> list[str]:
        """Messages logged with status discard, error or fatal."""
        return [m for s, _, m in self.messages if s in ("discard", "error", "fatal")]

    # --------------------------------------------------------------- variables
    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise UnknownVariableError(
                f"{self.name}: no variable {name!r} in {self.path.name}") from None

    def vr(self, names) -> list[int]:
        return [self.variable(n).valueReference for n in names]

    def set(self, values: dict) -> None:
        """Set variables by name (Real, Integer, Boolean, String)."""
        groups: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            v = self.variable(name)
            vrs, vals = groups.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            if v.type == "Real":
                vals.append(float(value))
            elif v.type in ("Integer", "Enumeration"):
                vals.append(int(value))
            elif v.type == "Boolean":
                if isinstance(value, str):
                    value = value.strip().lower() in ("1", "true")
                vals.append(bool(value))
            else:
                vals.append(str(value))
        for kind, (vrs, vals) in groups.items():
            if kind == "Real":
                self.fmu.setReal(vrs, vals)
            elif kind in ("Integer", "Enumeration"):
                self.fmu.setInteger(vrs, vals)
            elif kind == "Boolean":
                self.fmu.setBoolean(vrs, vals)
            else:
                self.fmu.setString(vrs, vals)

    def get(self, names) -> list:
        """Values by name, in the order given."""
        out = []
        for name in names:
            v = self.variable(name)
            if v.type == "Real":
                out.append(self.fmu.getReal([v.valueReference])[0])
            elif v.type in ("Integer", "Enumeration"):
                out.append(self.fmu.getInteger([v.valueReference])[0])
            elif v.type == "Boolean":
                out.append(bool(self.fmu.getBoolean([v.valueReference])[0]))
            else:
                s = self.fmu.getString([v.valueReference])[0]
                out.append(s.decode() if isinstance(s, bytes) else s)
        return out

    def get_real(self, vrs) -> list[float]:
        return self.fmu.getReal(vrs)

    def real_reader(self, vrs):
        """A function that reads the Real variables ``vrs`` (value references) into a list.

        The ctypes arrays are made once; the call goes through FMPy's raw
        ``fmi2GetReal`` (which raises ``FMICallException`` on a bad status).
        """
        n = len(vrs)
        refs = (fmi2ValueReference * n)(*vrs)
        buf = (fmi2Real * n)()
        raw, component = self.fmu.fmi2GetReal, self.fmu.component

        def read():
            raw(component, refs, n, buf)
            return buf[:]
        return read

    def real_writer(self, vrs):
        """A function that sets the Real variables ``vrs`` from a sequence of values."""
        n = len(vrs)
        refs = (fmi2ValueReference * n)(*vrs)
        arr_t = fmi2Real * n
        raw, component = self.fmu.fmi2SetReal, self.fmu.component

        def write(values):
            raw(component, refs, n, arr_t(*values))
        return write

    def set_real(self, vrs, values) -> None:
        self.fmu.setReal(vrs, values)

    # --------------------------------------------------------------- life cycle
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None,
                   parameters: dict | None = None) -> None:
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        if parameters:
            self.set(parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        self.time = t + h

    def reset(self) -> None:
        self.fmu.reset()
        self.time = None

    def get_state(self):
        return self.fmu.getFMUState()

    def set_state(self, state) -> None:
        self.fmu.setFMUState(state)

    def free_state(self, state) -> None:
        self.fmu.freeFMUState(state)

    def serialize_state(self, state) -> bytes:
        return bytes(self.fmu.serializeFMUState(state))

    def deserialize_state(self, data: bytes):
        return self.fmu.deSerializeFMUstate(bytes(data))

    def close(self) -> None:
        """Terminate (if initialised) and free the instance; always removes the unzipped files."""
        try:
            if self._instantiated:
                try:
                    if self.time is not None:
                        self.fmu.terminate()
                finally:
                    self.fmu.freeInstance()
                    self._instantiated = False
        finally:
            self._cleanup_dir()

    def _cleanup_dir(self) -> None:
        if self._own_dir and self.unzip_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)
            self.unzip_dir = None

    def __enter__(self) -> "FmuUnit":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
