"""What the three FMU slave classes share: variable tables, a complete modelDescription,
errors that always reach the host, checked communication points and full FMU state.

pythonfmu leaves four gaps that this module fills:

* it writes no units, no ``InitialUnknowns`` and no output ``dependencies``:
  :meth:`SlaveBase.to_xml` completes the model description (the builder calls it);
* it saves only registered variables in an FMU state: :meth:`SlaveBase._get_fmu_state`
  adds the cores' internal state (integrator, integral action, time);
* a Python exception becomes ``fmi2Fatal`` with a message that is dropped unless
  debug logging is on: the slaves catch their errors, and :class:`HostLogger`
  calls the host's ``fmi2CallbackLogger`` directly so that errors are logged
  whatever the debug-logging setting;
* ``do_step`` can only succeed or return ``fmi2Discard``, and any other call only
  ``fmi2OK`` or (by an exception) ``fmi2Fatal``. Freeing an instance after a fatal
  exception corrupted the embedded interpreter of our test host, so the slaves
  never raise: an invalid parameter is logged at ``fmi2ExitInitializationMode`` and
  every later ``fmi2DoStep`` returns ``fmi2Discard`` with the reason.
"""
from __future__ import annotations

import ctypes
import math
import weakref
from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

__all__ = ["Var", "SlaveBase", "HostLogger", "UNITS"]

# unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
UNITS = {
    "m": dict(m=1), "m/s": dict(m=1, s=-1), "m/s2": dict(m=1, s=-2),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1),
    "N.m": dict(kg=1, m=2, s=-2), "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1),
    "kg": dict(kg=1), "kg.m2": dict(kg=1, m=2), "s": dict(s=1), "m.s": dict(m=1, s=1),
    "1/s": dict(s=-1), "1/s2": dict(s=-2), "1/s3": dict(s=-3), "1": {},
}


class _CallbackFunctions(ctypes.Structure):
    """``fmi2CallbackFunctions`` (FMI 2.0, fmi2FunctionTypes.h)."""
    _fields_ = [("logger", ctypes.c_void_p), ("allocateMemory", ctypes.c_void_p),
                ("freeMemory", ctypes.c_void_p), ("stepFinished", ctypes.c_void_p),
                ("componentEnvironment", ctypes.c_void_p)]


_LOGGER_T = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                             ctypes.c_char_p, ctypes.c_char_p)


def _library_ranges(name_part: str) -> list[tuple[int, int]]:
    ranges = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                if name_part in line:
                    lo, hi = line.split()[0].split("-")
                    ranges.append((int(lo, 16), int(hi, 16)))
    except OSError:
        pass
    return ranges


class HostLogger:
    """Calls the host's ``fmi2CallbackLogger`` directly, bypassing pythonfmu's debug filter.

    pythonfmu 0.7 passes the address of its C++ logger (``Fmi2Logger``: vptr,
    ``bool debugLogging_``, ``std::string instanceName_``, ``std::vector categories_``,
    ``const fmi2CallbackFunctions* f_``) as the ``logger`` keyword. The layout is
    used only after two checks: the vtable pointer lies in the FMU's own shared
    library, and the ``std::string`` at offset 16 holds this instance's name.
    Otherwise :attr:`available` is False and messages go to pythonfmu's queue
    (logged only with debug logging on).
    """

    def __init__(self, logger_address, instance_name: str, model_identifier: str) -> None:
        self.available = False
        self._fn = None
        self._env = None
        self._name = instance_name.encode()
        try:
            self._attach(int(logger_address), model_identifier)
        except (TypeError, ValueError, OSError):  # pragma: no cover - defensive
            self.available = False

    def _attach(self, base: int, model_identifier: str) -> None:
        if base == 0:
            return
        ranges = _library_ranges(f"/{model_identifier}.so") + _library_ranges(f"/{model_identifier}_pythonfmu.so")
        vptr = ctypes.c_void_p.from_address(base).value or 0
        if not any(lo <= vptr < hi for lo, hi in ranges):
            return
        data = ctypes.c_void_p.from_address(base + 16).value
        size = ctypes.c_size_t.from_address(base + 24).value
        if size != len(self._name) or not data or ctypes.string_at(data, size) != self._name:
            return
        f = ctypes.c_void_p.from_address(base + 72).value
        if not f:
            return
        cb = _CallbackFunctions.from_address(f)
        if not cb.logger:
            return
        self._fn = _LOGGER_T(cb.logger)
        self._env = cb.componentEnvironment
        self.available = True

    def __call__(self, status: int, category: str, message: str) -> bool:
        if not self.available:
            return False
        # the message is a printf format for the host: escape '%'
        self._fn(self._env, self._name, int(status), category.encode(), message.replace("%", "%%").encode())
        return True


@dataclass(frozen=True)
class Var:
    """One FMI variable: name, causality, unit, description (and FMI type)."""

    name: str
    causality: str          # "parameter", "input", "output"
    unit: str | None
    description: str
    kind: type = float      # float, bool, int, str
    allow_inf: bool = False  # a Real parameter that may be +inf (written "INF")


_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_TYPES = {float: Real, bool: Boolean, int: Integer, str: String}


def vec(name: str, causality: str, unit, description: str, kind=float, allow_inf=False) -> list[Var]:
    """Three indexed variables ``name[1..3]`` for x, y, z or joints 1, 2, 3."""
    return [Var(f"{name}[{i}]", causality, unit, f"{description} ({i})", kind, allow_inf) for i in (1, 2, 3)]


class SlaveBase(Fmi2Slave):
    """Base of the project's slave classes.

    Subclasses define ``VARIABLES`` (list of :class:`Var`), ``values`` (a dict
    holding parameters and inputs by name), ``_output(name)``,
    ``_build()`` (construct the pure core from the parameters at the end of
    initialisation), ``_advance(t, h)`` and ``_internal_state`` /
    ``_restore_internal``. ``OUTPUT_DEPENDS_ON_INPUTS`` says whether outputs
    have direct feedthrough.
    """

    VARIABLES: list[Var] = []
    OUTPUT_DEPENDS_ON_INPUTS = False
    DEFAULT_STEP = 1e-3
    DEFAULT_STOP = 4.0
    TIME_TOL = 1e-9

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.host_log = HostLogger(kwargs.get("logger", 0), self.instance_name, self.modelName)
        self.values = {v.name: self.default_value(v) for v in self.VARIABLES if v.causality != "output"}
        self.time = 0.0
        self.start_time = 0.0
        self.steps = 0
        self.failed: str | None = None   # the reason the instance can no longer step
        self.initialized = False
        # the accessors reach the instance through a weak proxy: no reference cycle, so the
        # instance is freed when pythonfmu releases it (while the FMU's library is loaded),
        # not by a later garbage collection
        me = weakref.proxy(self)
        for v in self.VARIABLES:
            cls = _TYPES[v.kind]
            kw = dict(causality=_CAUSALITY[v.causality], description=f"{v.description}"
                      + (f" [{v.unit}]" if v.unit and v.unit != "1" else ""))
            if v.causality == "parameter":
                kw["variability"] = Fmi2Variability.fixed
            if v.causality == "output":
                getter = (lambda n=v.name, k=v.kind: me._get_output(n, k))
                setter = None
            else:
                getter = (lambda n=v.name: me.values[n])
                setter = (lambda value, var=v: me._set_value(var, value))
            self.register_variable(cls(v.name, getter=getter, setter=setter, **kw), nested=False)

    # ---------------------------------------------------------------- variables
    def get_real(self, vrs):
        """pythonfmu's ``get_real`` without its per-value dispatch (the hot path of a master).

        Where the slave offers all its outputs at once (:meth:`_all_outputs`), they are
        read from that dict; any failure falls back to the per-variable getters, which
        log the error and return the last valid values.
        """
        getters = self.__dict__.get("_real_getters")
        if getters is None:
            getters = self._real_getters = {vr: v.getter for vr, v in self.vars.items() if isinstance(v, Real)}
            self._output_names = {vr: v.name for vr, v in self.vars.items()
                                  if isinstance(v, Real) and v.causality == Fmi2Causality.output}
        names = self._output_names
        try:
            y = self._all_outputs()
        except Exception:  # noqa: BLE001 - the getters below report it
            y = None
        try:
            if y is not None:
                return [y[names[vr]] if vr in names else getters[vr]() for vr in vrs]
            return [getters[vr]() for vr in vrs]
        except KeyError:
            return super().get_real(vrs)     # raises pythonfmu's TypeError for a non-Real

    def _all_outputs(self):
        """All Real outputs by name at the current inputs and state, or None (then per-variable getters)."""
        return None

    def set_real(self, vrs, values):
        """pythonfmu's ``set_real`` without its per-value dispatch; a non-finite value takes the
        checked path of :meth:`_set_value` (logged, and the next doStep discarded)."""
        table = self.__dict__.get("_real_vars")
        if table is None:
            by_name = {v.name: v for v in self.VARIABLES}
            table = self._real_vars = {vr: by_name[v.name] for vr, v in self.vars.items()
                                       if isinstance(v, Real) and by_name[v.name].causality != "output"}
        store = self.values
        try:
            for vr, value in zip(vrs, values):
                var = table[vr]
                if value - value != 0.0:           # NaN or +-inf
                    self._set_value(var, value)
                else:
                    store[var.name] = value
        except KeyError:
            return super().set_real(vrs, values)   # pythonfmu's TypeError for a non-Real or an output
        self._inputs_changed(None)

    def default_value(self, var: Var):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _set_value(self, var: Var, value):
        name, kind = var.name, var.kind
        if kind is float:
            value = float(value)
            if value - value != 0.0 and not (var.allow_inf and value == math.inf):   # NaN or +-inf
                self.error(f"{var.causality} {name} = {value!r} is not finite; the next doStep will be discarded")
                self.failed = f"{var.causality} {name} = {value!r} is not finite"
        elif kind is bool:
            value = bool(value)
        elif kind is int:
            value = int(value)
        else:
            value = str(value)
        self.values[name] = value
        self._inputs_changed(name)

    def _inputs_changed(self, name: str) -> None:
        """Hook: a parameter or input changed (the controller recomputes lazily)."""

    def _get_output(self, name: str, kind):
        try:
            return self._output(name)
        except Exception as exc:  # noqa: BLE001 - a slave must never raise into the host
            reason = f"{type(exc).__name__}: {exc}"
            if self.initialized:      # before that, parameters may be half set
                self.failed = reason
            self.error(f"cannot compute output {name}: {reason}")
            return self._fallback_output(name)

    def _fallback_output(self, name: str):
        return 0.0

    def vector(self, name: str) -> tuple:
        return tuple(self.values[f"{name}[{i}]"] for i in (1, 2, 3))

    # ---------------------------------------------------------------- logging
    def error(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log an error so that it reaches the host whatever the debug-logging setting."""
        category = f"logStatus{status.name.capitalize()}"
        if not self.host_log(int(status), category, message):
            self.log(message, status)

    # ---------------------------------------------------------------- FMI calls
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)
        self.time = self.start_time

    def exit_initialization_mode(self):
        # never raise into pythonfmu: an exception becomes fmi2Fatal, and freeing an
        # instance after that corrupted the embedded interpreter of our test host
        try:
            self._build()
        except Exception as exc:  # noqa: BLE001
            self.failed = f"invalid parameters of {self.instance_name}: {exc}"
            self.error(f"{self.failed}; every doStep will be discarded")
        self.initialized = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not (step_size > 0.0 and math.isfinite(step_size)):
            self.error(f"communicationStepSize must be > 0 and finite, but was {step_size:.16g}", Fmi2Status.discard)
            return False
        if abs(current_time - self.time) > self.TIME_TOL * max(1.0, abs(self.time)):
            self.error(f"Expected currentCommunicationPoint = {self.time:.16g} but was {current_time:.16g}",
                       Fmi2Status.discard)
            return False
        if self.failed:
            self.error(f"doStep at t = {current_time:.16g} discarded: {self.failed}", Fmi2Status.discard)
            return False
        try:
            self._advance(current_time, step_size)
        except Exception as exc:  # noqa: BLE001
            self.failed = f"{type(exc).__name__}: {exc}"
            self.error(f"doStep at t = {current_time:.16g} failed: {self.failed}", Fmi2Status.discard)
            return False
        # time as an integer step count while the step size is constant (t = t0 + n h,
        # the same float a counting master computes), else the sum
        self._uniform = self.steps == 0 or (self._uniform and step_size == self._last_h)
        self.steps += 1
        self._last_h = step_size
        self.time = (self.start_time + self.steps * step_size if self._uniform
                     else current_time + step_size)
        return True

    _last_h = 0.0
    _uniform = True

    # ---------------------------------------------------------------- FMU state
    def _get_fmu_state(self):
        return {"values": dict(self.values), "time": self.time, "start_time": self.start_time,
                "steps": self.steps, "failed": self.failed, "initialized": self.initialized,
                "last_h": self._last_h, "uniform": self._uniform, "internal": self._internal_state()}

    def _set_fmu_state(self, state):
        self.values = dict(state["values"])
        self.time = state["time"]
        self.start_time = state["start_time"]
        self.steps = state["steps"]
        self.failed = state["failed"]
        self._last_h = state["last_h"]
        self._uniform = state["uniform"]
        self.initialized = state["initialized"]
        self._restore_internal(state["internal"])

    def _internal_state(self):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _restore_internal(self, state) -> None:  # pragma: no cover - subclasses override
        raise NotImplementedError

    # ---------------------------------------------------------------- model description
    def to_xml(self, model_options=None):
        """pythonfmu's model description, completed: units, dependencies, InitialUnknowns."""
        root = super().to_xml(model_options or {})
        children = list(root)
        cs_index = next(i for i, c in enumerate(children) if c.tag == "CoSimulation")
        used = sorted({v.unit for v in self.VARIABLES if v.unit})
        units = Element("UnitDefinitions")
        for u in used:
            e = SubElement(units, "Unit", name=u)
            if UNITS[u]:
                SubElement(e, "BaseUnit", {k: str(x) for k, x in UNITS[u].items()})
        root.insert(cs_index + 1, units)
        if root.find("DefaultExperiment") is None:
            de = Element("DefaultExperiment", startTime="0", stopTime=repr(self.DEFAULT_STOP),
                         stepSize=repr(self.DEFAULT_STEP))
            mv_index = list(root).index(root.find("ModelVariables"))
            root.insert(mv_index, de)
        by_name = {v.name: v for v in self.VARIABLES}
        index = {}
        for i, sv in enumerate(root.find("ModelVariables"), start=1):
            name = sv.get("name")
            index[name] = i
            var = by_name[name]
            typed = sv[0]
            if var.unit and typed.tag == "Real":
                typed.set("unit", var.unit)
            if typed.get("start") in ("inf", "-inf"):
                typed.set("start", typed.get("start").upper())
            if var.causality == "output":
                sv.set("initial", "calculated")
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = SubElement(structure, "Outputs")
        inputs = [index[v.name] for v in self.VARIABLES if v.causality == "input"]
        deps = " ".join(str(i) for i in inputs) if self.OUTPUT_DEPENDS_ON_INPUTS else ""
        out_idx = [index[v.name] for v in self.VARIABLES if v.causality == "output"]
        for i in out_idx:
            SubElement(outputs, "Unknown", index=str(i), dependencies=deps)
        initial = SubElement(structure, "InitialUnknowns")
        for i in out_idx:
            SubElement(initial, "Unknown", index=str(i))
        return root
