"""FMI 3.0 co-simulation units in the master: :class:`Fmu3Unit`, an :class:`cosim.fmu.FmuUnit` over FMPy's
``FMU3Slave`` and the scalar view of its model description (:func:`cosim.description.scalar_view`), so a connection
is written the same way whichever side is FMI 3.0 (``docs/export.md``, "FMI 3.0 FMUs"). Registered in
:data:`cosim.fmu.FMI_KINDS`: ``FmuUnit(path)`` of an FMI 3.0 FMU makes one.

Imports: :mod:`cosim.description`, :mod:`cosim.fmu`, FMPy.
"""
from __future__ import annotations

import ctypes

from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3ValueReference

from .description import TYPES, FmuLoadError, array_size, is_fmi3, scalar_view
from .fmu import FMI_KINDS, FmuUnit

__all__ = ["is_fmi3", "scalar_view", "Fmu3Unit", "TYPES"]

_PY = {"Float32": float, "Int8": int, "UInt8": int, "Int16": int, "UInt16": int, "UInt32": int, "Int64": int,
       "UInt64": int}
_STATUS = ("ok", "warning", "discard", "error", "fatal")
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_GET = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(fmi3ValueReference), ctypes.c_size_t, _DOUBLE_P,
                        ctypes.c_size_t)
_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, fmi3Boolean,
                         ctypes.POINTER(fmi3Boolean), ctypes.POINTER(fmi3Boolean), ctypes.POINTER(fmi3Boolean),
                         ctypes.POINTER(fmi3Float64))


def _typed(t3: str, x):
    """A value (or a start value as the model description writes it) as the Python type of FMI 3.0 type t3."""
    kind = TYPES.get(t3)
    if kind == "Boolean":
        return x == "true" if isinstance(x, str) else bool(x)
    if kind == "Real":
        return float(x)
    if kind in ("Integer", "Enumeration"):
        return int(x)
    if t3 in _PY:
        return _PY[t3](x)
    return str(x)


class Fmu3Unit(FmuUnit):
    """One instance of an FMI 3.0 co-simulation FMU, with the interface of :class:`cosim.fmu.FmuUnit` over the
    scalar view (``FmuUnit(path, ...)`` of an FMI 3.0 FMU makes one). Instantiated without event mode and early
    return; a ``terminateSimulation`` of ``fmi3DoStep`` fails the step (status error, the reason in
    :attr:`messages`)."""

    def _load(self, logging_on: bool) -> None:
        if not hasattr(self.md, "fmi3"):
            self.md = scalar_view(self.md)
            self.variables = {v.name: v for v in self.md.modelVariables}
        md3 = self.md.fmi3
        self._extract()
        try:
            self.fmu = FMU3Slave(guid=md3.guid, unzipDirectory=self.unzip_dir,
                                 modelIdentifier=md3.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception for a missing library
            raise FmuLoadError(f"FMU {self.path}: cannot load its binary ({exc})") from None
        try:
            self.fmu.instantiate(loggingOn=logging_on, eventModeUsed=False, earlyReturnAllowed=False,
                                 logMessage=self._log3)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception when instantiate returns NULL
            logged = "; ".join(self.errors()[-3:])
            raise FmuLoadError(f"FMU {self.path}: fmi3InstantiateCoSimulation failed ({exc})"
                               + (f": {logged}" if logged else "")) from None
        self._instantiated = True
        # the last value set of every element (their start before): a part of an array is set with the rest
        self._current = {}
        for (v, i), s in zip(self.md.fmi3_elements, self.md.modelVariables):
            if v.causality in ("input", "parameter"):
                start = s.start
                if start is not None and s.type == "Real":
                    start = float(start)
                self._current.setdefault(v.valueReference, [None] * array_size(v))[i] = start
        lib = self.fmu.dll
        self._raw_get = _GET(ctypes.cast(lib.fmi3GetFloat64, ctypes.c_void_p).value)
        self._raw_set = _GET(ctypes.cast(lib.fmi3SetFloat64, ctypes.c_void_p).value)
        self._raw_step = _STEP(ctypes.cast(lib.fmi3DoStep, ctypes.c_void_p).value)
        self._plans = {}

    def _log3(self, env, status, category, message):
        self.messages.append((_STATUS[status] if 0 <= status < len(_STATUS) else str(status),
                              (category or b"").decode(errors="replace"), (message or b"").decode(errors="replace")))

    # --------------------------------------------------------------- values by name
    def _arrays(self, names):
        """``[(array variable, [(element, position among names)])]`` in the order of first appearance."""
        groups = {}
        for pos, name in enumerate(names):
            v, i = self.md.fmi3_elements[self.variable(name).valueReference]
            groups.setdefault(v.valueReference, (v, []))[1].append((i, pos))
        return list(groups.values())

    def _setter(self, t3):
        return {"Float64": self.fmu.setFloat64, "Float32": self.fmu.setFloat32, "Int32": self.fmu.setInt32,
                "Int8": self.fmu.setInt8, "UInt8": self.fmu.setUInt8, "Int16": self.fmu.setInt16,
                "UInt16": self.fmu.setUInt16, "UInt32": self.fmu.setUInt32, "Int64": self.fmu.setInt64,
                "UInt64": self.fmu.setUInt64, "Boolean": self.fmu.setBoolean, "String": self.fmu.setString,
                "Enumeration": self.fmu.setInt64}[t3]

    def _getter(self, t3):
        return {"Float64": self.fmu.getFloat64, "Float32": self.fmu.getFloat32, "Int32": self.fmu.getInt32,
                "Int8": self.fmu.getInt8, "UInt8": self.fmu.getUInt8, "Int16": self.fmu.getInt16,
                "UInt16": self.fmu.getUInt16, "UInt32": self.fmu.getUInt32, "Int64": self.fmu.getInt64,
                "UInt64": self.fmu.getUInt64, "Boolean": self.fmu.getBoolean, "String": self.fmu.getString,
                "Enumeration": self.fmu.getInt64}[t3]

    def set(self, values: dict) -> None:
        """Set scalars by name; an array is set whole, its other elements keeping their last values."""
        names = list(values)
        given = list(values.values())
        for v, parts in self._arrays(names):
            full = list(self._current.get(v.valueReference, [None] * array_size(v)))
            for i, pos in parts:
                full[i] = given[pos]
            if any(x is None for x in full):
                missing = [f"{v.name}[{i + 1}]" for i, x in enumerate(full) if x is None]
                raise FMICallException(f"set {v.name}: {', '.join(missing)} have no value (no start value, "
                                       "never set): an FMI 3.0 array is set whole", 3)
            full = [_typed(v.type, x) for x in full]
            self._setter(v.type)([v.valueReference], full)
            self._current[v.valueReference] = full

    def get(self, names) -> list:
        out = [None] * len(names)
        for v, parts in self._arrays(list(names)):
            n = array_size(v)
            got = self._getter(v.type)([v.valueReference], n) if v.type != "String" else \
                self.fmu.getString([v.valueReference], n)
            for i, pos in parts:
                x = got[i]
                out[pos] = x.decode() if isinstance(x, bytes) else (bool(x) if v.type == "Boolean" else x)
        return out

    def get_real(self, vrs) -> list[float]:
        return self.get([self.md.modelVariables[k].name for k in vrs])

    def set_real(self, vrs, values) -> None:
        self.set({self.md.modelVariables[k].name: x for k, x in zip(vrs, values)})

    def real_reader(self, vrs):
        names = [self.md.modelVariables[k].name for k in vrs]
        return lambda: self.get(names)

    def real_writer(self, vrs):
        return lambda values: self.set_real(vrs, values)

    # --------------------------------------------------------------- the exchange's raw calls
    def _plan(self, refs, n):
        """The arrays behind the pseudo value references ``refs[:n]``: the fmi3 value references (a ctypes
        array), the number of values, a buffer, and each scalar's position in the buffer."""
        key = (ctypes.addressof(refs), n)
        plan = self._plans.get(key)
        if plan is None:
            names = [self.md.modelVariables[refs[k]].name for k in range(n)]
            arrays = self._arrays(names)
            offsets, total = {}, 0
            for v, _ in arrays:
                offsets[v.valueReference] = total
                total += array_size(v)
            where = [0] * n
            for v, parts in arrays:
                for i, pos in parts:
                    where[pos] = offsets[v.valueReference] + i
            vr3 = (fmi3ValueReference * len(arrays))(*[v.valueReference for v, _ in arrays])
            plan = (vr3, len(arrays), total, (ctypes.c_double * max(total, 1))(), where, arrays, offsets)
            self._plans[key] = plan
        return plan

    def raw_calls(self):
        """``(component, get_real, set_real, do_step)`` with the signatures of the FMI 2.0 calls the master's
        exchange makes (pseudo value references; ``do_step(component, t, h, flag)``), each returning the FMI
        status. Python functions: the compiled loop of :mod:`cosim.native_exchange` does not take them, the
        Python loop runs."""
        get, put, step, current = self._raw_get, self._raw_set, self._raw_step, self._current

        def get_real(component, refs, size, dest):
            vr3, n3, total, buf, where, _, _ = self._plan(refs, int(getattr(size, "value", size)))
            status = get(component, vr3, n3, buf, total)
            if status <= 1:
                for k, w in enumerate(where):
                    dest[k] = buf[w]
            return status

        def set_real(component, refs, size, src):
            vr3, n3, total, buf, where, arrays, offsets = self._plan(refs, int(getattr(size, "value", size)))
            for v, _ in arrays:                      # the elements not set here keep their last values
                o = offsets[v.valueReference]
                for i, x in enumerate(current[v.valueReference]):
                    buf[o + i] = x
            for k, w in enumerate(where):
                buf[w] = src[k]
            status = put(component, vr3, n3, buf, total)
            if status <= 1:
                for v, _ in arrays:
                    o = offsets[v.valueReference]
                    current[v.valueReference] = buf[o:o + array_size(v)]
            return status

        event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
        refs = tuple(ctypes.byref(x) for x in (event, terminate, early, last))

        def do_step(component, t, h, flag):
            status = step(component, t, h, bool(flag), *refs)
            if status <= 1 and terminate.value:
                self.messages.append(("error", "cosim", f"fmi3DoStep from t = {t!r}: the FMU asked to terminate "
                                      "the simulation (terminateSimulation = fmi3True)"))
                return 3
            return status

        return ctypes.c_void_p(self.fmu.component), get_real, set_real, do_step

    # --------------------------------------------------------------- life cycle
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None,
                   parameters: dict | None = None) -> None:
        """The FMI 3.0 start-up: parameters set in *Instantiated*, ``fmi3EnterInitializationMode`` (the
        experiment), the inputs set in *Initialization Mode*, ``fmi3ExitInitializationMode`` (to *Step Mode*)."""
        parameters = parameters or {}
        inputs = {k: v for k, v in parameters.items() if self.variable(k).causality == "input"}
        self.set({k: v for k, v in parameters.items() if k not in inputs})
        self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        self.set(inputs)
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, t: float, h: float) -> None:
        _, _, _, do_step = self.raw_calls()
        status = do_step(self.fmu.component, t, h, True)
        if status > 1:
            raise FMICallException("fmi3DoStep", status)
        self.time = t + h

    def deserialize_state(self, data: bytes):
        return self.fmu.deserializeFMUState(bytes(data))


FMI_KINDS["3"] = Fmu3Unit
