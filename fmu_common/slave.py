"""The pythonfmu 0.7 FMI 2.0 adapter of a unit: :class:`SlaveBase`, the base of the units' pythonfmu slave classes.
A slave class names its unit's declaration (:class:`~fmu_common.model_description.UnitDeclaration`), from which it
registers its variables and writes its model description. It holds the variable tables of a slave class, the
guarded FMI entry points (getters, setters, life cycle, FMU state) and the FMI 2.0 co-simulation modes
(:data:`MODES`), and composes the pieces beside it: the call guard (:mod:`fmu_common.call_guard`), the state format
(:mod:`fmu_common.fmu_state`), the model description (:mod:`fmu_common.model_description`) and what pythonfmu 0.7
leaves out (:mod:`fmu_common.pythonfmu_gaps`). What each FMI call does and why: ``docs/interface.md`` and
``docs/reliability.md``.

Imports: :mod:`fmu_common.call_guard`, :mod:`fmu_common.fmu_state`, :mod:`fmu_common.model_description`,
:mod:`fmu_common.params`, :mod:`fmu_common.pythonfmu_gaps`, pythonfmu.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import math
from dataclasses import dataclass, field
from operator import itemgetter

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu import __version__ as PYTHONFMU_VERSION
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from fmu_common.call_guard import Refused, fmi_call, refusal
from fmu_common.fmu_state import STATE_VERSION, FmuState, state_from_bytes, state_to_bytes
from fmu_common.model_description import (TYPE_NAME, UnitDeclaration, fmi2_description, fmu_guid, variability,
                                          variable_description)
from fmu_common.params import Var
from fmu_common.pythonfmu_gaps import HostLogger, keep_script_globals, tidy_sys_path

__all__ = ["SlaveBase", "MODES", "Fmi2Status"]

# the FMI 2.0 co-simulation states a slave can be in (fmi2Reset makes a new Python instance)
INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = ("instantiated", "initialization mode", "step mode",
                                                      "terminated")
MODES = (INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED)
_SETTABLE_IN = {"parameter": (INSTANTIATED, INITIALIZATION),            # variability="fixed"
                "tunable": (INSTANTIATED, INITIALIZATION, STEPPING),   # a parameter with tunable=True
                "input": (INSTANTIATED, INITIALIZATION, STEPPING), "output": ()}


def _settable_in(var) -> tuple:
    """The modes in which ``var`` may be set."""
    return _SETTABLE_IN["tunable" if var.causality == "parameter" and var.tunable else var.causality]


_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
                "discrete": Fmi2Variability.discrete}
_TYPES = {float: Real, bool: Boolean, int: Integer, str: String}
_INF = math.inf
_NEUTRAL = {float: math.nan, bool: False, int: 0, str: ""}   # returned for a value that cannot be read


def _names(names) -> str:
    """Variable names for a message: the first few, and how many in all."""
    names = sorted(names)
    return ", ".join(names) if len(names) <= 4 else f"{', '.join(names[:4])} and {len(names) - 4} more"


def _neutral_list(kind):
    """The fallback of a guarded getter: one neutral value per value reference."""
    def fallback(vrs, *_):
        try:
            return [_NEUTRAL[kind]] * len(vrs)
        except BaseException:  # noqa: BLE001 - vrs comes from pythonfmu's C++ as a list
            return []
    return fallback


def _step_time(t0: float, n: int, h: float) -> float:
    """The time after ``n`` steps of ``h`` from ``t0``: ``t0 + n h`` (the float a counting master computes)."""
    return t0 + n * h


def _int_text(value) -> str:
    """``value`` for a message: an int of more than 20 digits by its first digits and its length."""
    text = repr(value)
    return text if len(text) <= 20 else f"{text[:6]}...({len(text)} characters)"


def _vr_text(vr) -> str:
    """A value reference as the host passed it (pythonfmu hands it to Python as a signed int)."""
    return str(vr % 2**32) if isinstance(vr, int) else repr(vr)


class SlaveBase(Fmi2Slave):
    """Base of the project's slave classes.

    Subclasses define ``DECLARATION`` (the unit's :class:`~fmu_common.model_description.UnitDeclaration`:
    variables, start values, dependencies, default experiment; ``VARIABLES`` is set from it, a list of
    :class:`Var`), ``_build_core(values)`` (the pure core from the parameter values; raises on
    invalid ones), ``_all_outputs()`` (the values of all outputs, a tuple in the order of the output
    variables in ``VARIABLES``), ``_advance(t, h)``,
    ``_internal_state()``, ``_check_internal(internal)`` and ``_restore_internal(core,
    internal)``. An FMU script's class may set ``description`` (pythonfmu's convention): its FMU's
    description instead of the declaration's.

    The FMI calls pythonfmu makes are all guarded by :func:`fmi_call`; their behaviour
    per call is in ``docs/interface.md``.
    """

    DECLARATION: UnitDeclaration | None = None
    VARIABLES: list[Var] = []      # DECLARATION's variables
    TIME_TOL = 1e-9
    _tables_of: dict = {}          # class -> _Tables (the same for every instance of a class)

    def __init_subclass__(cls, **kwargs):
        """Take back the reference to the script module's globals that pythonfmu 0.7 drops
        (:func:`~fmu_common.pythonfmu_gaps.keep_script_globals`)."""
        super().__init_subclass__(**kwargs)
        keep_script_globals(cls)
        if cls.__dict__.get("DECLARATION") is not None:
            cls.VARIABLES = list(cls.DECLARATION.variables)

    @classmethod
    def declaration(cls) -> UnitDeclaration:
        """What this slave's FMU declares: :attr:`DECLARATION`, with the class's ``description`` if it sets one."""
        text = getattr(cls, "description", None)
        return cls.DECLARATION if text is None else dataclasses.replace(cls.DECLARATION, description=text)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        tidy_sys_path(kwargs.get("resources"))
        self.host_log = HostLogger(kwargs.get("logger", 0), self.instance_name, self.modelName)
        self._t = _Tables.of(type(self))
        self.values = dict(self.DECLARATION.start)       # every variable but the outputs, in VARIABLES' order
        self.guid = self._t.guid()
        self.core = None
        self.mode = INSTANTIATED
        self.time = 0.0
        self.start_time = 0.0
        self.steps = 0
        self._last_h = 0.0
        self._uniform = True
        self.invalid: str | None = None      # why the parameters cannot give a core (until fmi2Reset)
        self.stale: set[str] = set()         # variables whose last set was refused and not set again
        self._last_outputs = tuple(False if self._t.by_name[n].kind is bool else 0.0   # returned if outputs fail
                                   for n in self._t.output_names)
        for v in self.VARIABLES:
            kw = dict(causality=_CAUSALITY[v.causality], description=variable_description(v))
            if variability(v) is not None:
                kw["variability"] = _VARIABILITY[variability(v)]
            # the guarded get_*/set_* below never use pythonfmu's per-variable accessors: give
            # module-level functions, so that no closure refers to the instance (no cycle)
            self.register_variable(_TYPES[v.kind](v.name, getter=_unused, setter=_unused, **kw), nested=False)

    @property
    def initialized(self) -> bool:
        return self.mode in (STEPPING, TERMINATED)

    def vector(self, name: str) -> tuple:
        """``(values["name[1]"], .., values["name[n]"])``, ``n`` the entries ``VARIABLES`` declares (the keys are
        found once per class)."""
        return self._t.vector_getter(name)(self.values)

    # ---------------------------------------------------------------- logging
    def error(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log an error so that it reaches the host whatever the debug-logging setting (never raises)."""
        try:
            category = f"logStatus{status.name.capitalize()}"
            if not self.host_log(int(status), category, message):
                self.log(message, status)
        except BaseException:  # noqa: BLE001 - logging must not turn into fmi2Fatal
            pass

    # ---------------------------------------------------------------- getters
    def _outputs_now(self, call: str) -> tuple:
        """All outputs at the current inputs and state (:meth:`_all_outputs`); the last valid ones if they
        fail, with a warning (the call answers fmi2Warning behind the C front; the next doStep discards)."""
        try:
            y = self._all_outputs()
        except Exception as exc:  # noqa: BLE001 - reported, and the host gets the last valid values
            self.error(f"{call}: cannot compute the outputs of {self.instance_name}: {type(exc).__name__}: "
                       f"{exc}; returning the last valid values", Fmi2Status.warning)
            return self._last_outputs
        self._last_outputs = y
        return y

    def _get_checked(self, call: str, kind: type, vrs) -> list:
        """Values of ``vrs`` one by one; an unknown reference or a variable of another type gives
        the neutral value (NaN, 0, False, "") and is logged."""
        by_vr, out, bad, y = self._t.by_vr, [], [], None
        for vr in vrs:
            var = by_vr.get(vr) if isinstance(vr, int) else None
            if var is None:
                bad.append(f"value reference {_vr_text(vr)} is not a variable of {self.modelName}")
                out.append(_NEUTRAL[kind])
            elif var.kind is not kind:
                bad.append(f"{var.name} (value reference {vr}) is a {TYPE_NAME[var.kind]} variable, "
                           f"not a {TYPE_NAME[kind]}")
                out.append(_NEUTRAL[kind])
            elif var.causality == "output":
                y = self._outputs_now(call) if y is None else y
                out.append(y[self._t.output_index[var.name]])
            else:
                out.append(self.values[var.name])
        if bad:
            self.error(refusal(call, Refused("; ".join(bad), f"{len(bad)} of {len(out)} values returned as "
                                              f"{_NEUTRAL[kind]!r}")))
        return out

    @fmi_call("fmi2GetReal", _neutral_list(float))
    def get_real(self, vrs):
        """The hot path of a master reads the same Real outputs at every step: their positions among
        the outputs are looked up once per set of value references (:meth:`_Tables.output_reader`)."""
        read = self._t.output_reader(vrs)
        if read is None:
            return self._get_checked("fmi2GetReal", float, vrs)
        return read(self._outputs_now("fmi2GetReal"))

    @fmi_call("fmi2GetInteger", _neutral_list(int))
    def get_integer(self, vrs):
        return self._get_checked("fmi2GetInteger", int, vrs)

    @fmi_call("fmi2GetBoolean", _neutral_list(bool))
    def get_boolean(self, vrs):
        return self._get_checked("fmi2GetBoolean", bool, vrs)

    @fmi_call("fmi2GetString", _neutral_list(str))
    def get_string(self, vrs):
        return self._get_checked("fmi2GetString", str, vrs)

    # ---------------------------------------------------------------- setters
    def _check_value(self, var: Var, kind: type, value):
        """The value to store, or raise :class:`Refused` naming the variable and the value."""
        if kind is float:
            if not isinstance(value, float | int) or isinstance(value, bool):
                raise Refused(f"{var.name} = {value!r} is not a Real")
            try:
                value = float(value)
            except OverflowError:                # an int no double holds (a restored state can carry one)
                raise Refused(f"{var.name} = {_int_text(value)} is not a Real: no double holds it") from None
            if value - value != 0.0 and not (var.allow_inf and value == math.inf):   # NaN or +-inf
                raise Refused(f"{var.causality} {var.name} = {value!r} is not finite")
        elif kind is int:
            if not isinstance(value, int) or isinstance(value, bool):
                raise Refused(f"{var.name} = {value!r} is not an Integer")
            if not -2**31 <= value < 2**31:      # fmi2Integer (a restored state can carry any int)
                raise Refused(f"{var.name} = {_int_text(value)} is outside the 32-bit range of an Integer")
        elif kind is bool:
            if not isinstance(value, bool | int):
                raise Refused(f"{var.name} = {value!r} is not a Boolean")
            value = bool(value)
        elif not isinstance(value, str):
            raise Refused(f"{var.name} = {value!r} is not a String")
        elif not value.isascii():
            try:                                 # what pythonfmu's fmi2GetString must encode (a restored state
                value.encode("utf-8")            # can carry a lone surrogate)
            except UnicodeEncodeError as exc:
                raise Refused(f"{var.name} = {value[:40]!r} is not valid UTF-8 text: {exc.reason}") from None
        return value

    def _set_checked(self, call: str, kind: type, vrs, values) -> None:
        """Check every element; store all of them, or none (a refused call has no effect on values).

        A refused call marks the variables it named that may be set now as stale: they keep their
        last accepted value, and every doStep is discarded until each is set again (the only way
        pythonfmu lets the error reach the host as a status)."""
        by_vr, problems, settable, accepted = self._t.by_vr, [], [], []
        values = list(values)
        if len(values) != len(vrs):
            raise Refused(f"{len(vrs)} value references but {len(values)} values")
        for vr, value in zip(vrs, values):
            var = by_vr.get(vr) if isinstance(vr, int) else None
            if var is None:
                problems.append(f"value reference {_vr_text(vr)} is not a variable of {self.modelName}")
                continue
            if var.kind is not kind:
                problems.append(f"{var.name} (value reference {vr}) is a {TYPE_NAME[var.kind]} variable, "
                                f"not a {TYPE_NAME[kind]}")
                continue
            if self.mode not in _settable_in(var):
                problems.append(self._not_settable(var))
                continue
            settable.append(var.name)
            try:
                accepted.append((var.name, self._check_value(var, kind, value)))
            except Refused as exc:
                problems.append(str(exc))
        retuned = [n for n, _ in accepted if self._t.by_name[n].causality == "parameter"]
        if not problems and retuned and self.mode == STEPPING and self.core is not None:
            try:                                 # a tunable parameter in step mode: a new core, the same state
                core = self._build_core({**self.values, **dict(accepted)})
                self._restore_internal(core, self._internal_state())
            except Exception as exc:  # noqa: BLE001 - every doStep reports it, as after initialisation
                self.invalid = f"invalid parameters of {self.instance_name} (set in step mode): {exc}"
            else:
                self.core = core
        if problems:
            tail = "nothing of this call was stored"
            if settable:
                tail += (f" ({_names(settable)} keep {'its' if len(settable) == 1 else 'their'} last accepted "
                         f"value{'s' if len(settable) > 1 else ''}), and every doStep is discarded until "
                         f"{'it is' if len(settable) == 1 else 'they are'} set again")
            # a tunable parameter refused in step mode keeps its value and the run goes on, as a fixed one
            self.stale.update(n for n in settable
                              if not (self.mode == STEPPING and self._t.by_name[n].causality == "parameter"))
            raise Refused("; ".join(problems), tail)
        self.values.update(accepted)
        self.stale.difference_update(settable)
        self._inputs_changed(None if retuned and self.mode == STEPPING else [n for n, _ in accepted])

    def _not_settable(self, var: Var) -> str:
        if var.causality == "output":
            return f"{var.name} is an output: it cannot be set"
        if self.mode == TERMINATED:
            return f"{var.name} cannot be set after fmi2Terminate"
        return (f"{var.name} is a fixed parameter: it can be set only before fmi2ExitInitializationMode "
                f"(now in {self.mode}); its value stays {self.values[var.name]!r}")

    @fmi_call("fmi2SetReal")
    def set_real(self, vrs, values):
        """The hot path of a master sets the same finite inputs at every step: their names are
        looked up once per mode and set of value references (:meth:`_Tables.settable_names`),
        and one sum tells that every value is finite (a NaN or an infinity makes it NaN or
        infinite; finite values whose sum overflows take the checked path, which accepts them)."""
        names = self._t.settable_names(self.mode, vrs)
        total = sum(values) if names is not None and len(names) == len(values) else math.nan
        if total - total != 0.0:                 # not all settable, or NaN or +-inf among the values
            return self._set_checked("fmi2SetReal", float, vrs, values)
        self.values.update(zip(names, values))
        if self.stale:
            self.stale.difference_update(names)
        self._inputs_changed(names)

    @fmi_call("fmi2SetInteger")
    def set_integer(self, vrs, values):
        self._set_checked("fmi2SetInteger", int, vrs, values)

    @fmi_call("fmi2SetBoolean")
    def set_boolean(self, vrs, values):
        self._set_checked("fmi2SetBoolean", bool, vrs, values)

    @fmi_call("fmi2SetString")
    def set_string(self, vrs, values):
        self._set_checked("fmi2SetString", str, vrs, values)

    def _inputs_changed(self, names) -> None:
        """Hook: parameters or inputs were set (the slaves drop their cached outputs)."""

    # ---------------------------------------------------------------- life cycle
    def _require(self, *modes: str) -> None:
        if self.mode not in modes:
            raise Refused(f"{self.instance_name} is in {self.mode}; this call is allowed only in "
                          f"{' or '.join(modes)}")

    @fmi_call("fmi2SetupExperiment")
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._require(INSTANTIATED)
        if not isinstance(start_time, float | int) or not math.isfinite(start_time):
            raise Refused(f"startTime must be finite, but was {start_time!r}")
        self.start_time = self.time = float(start_time)

    @fmi_call("fmi2EnterInitializationMode")
    def enter_initialization_mode(self):
        self._require(INSTANTIATED)
        self.mode = INITIALIZATION

    @fmi_call("fmi2ExitInitializationMode")
    def exit_initialization_mode(self):
        """Build the core from the parameters; if they cannot give one, refuse with no effect (the
        instance stays in initialization mode, where valid parameters can be set and the call repeated)."""
        self._require(INITIALIZATION)
        stale = sorted(n for n in self.stale if self._t.by_name[n].causality == "parameter")
        try:
            if stale:
                raise ValueError(f"the last value set for {_names(stale)} was refused and not set again")
            core = self._build_core(self.values)
        except Exception as exc:  # noqa: BLE001 - the reason goes to the host; doStep repeats it
            self.invalid = f"invalid parameters of {self.instance_name}: {exc}"
            raise Refused(self.invalid, "the instance stays in initialization mode: set valid parameters and "
                          "call it again") from None
        self.invalid = None
        self.core = core
        self.mode = STEPPING
        self._inputs_changed(None)

    @fmi_call("fmi2Terminate")
    def terminate(self):
        self._require(STEPPING)
        self.mode = TERMINATED

    @fmi_call("fmi2DoStep", False, Fmi2Status.discard)
    def do_step(self, current_time: float, step_size: float) -> bool:
        t = self.time
        if not (self.mode == STEPPING and 0.0 < step_size < _INF and current_time + step_size < _INF
                and (current_time == t or abs(current_time - t) <= self.TIME_TOL * max(1.0, abs(t)))
                and not self.invalid and not self.stale):
            self._refuse_step(current_time, step_size)   # one test on the hot path; the reason here
        # time as an integer step count while the step size is constant (t = t0 + n h,
        # the same float a counting master computes), else the sum; worked out before anything moves
        n = self.steps + 1
        uniform = n == 1 or (self._uniform and step_size == self._last_h)
        end = _step_time(self.start_time, n, step_size) if uniform else current_time + step_size
        try:
            self._advance(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - transient: nothing changed, the host may repeat the step
            raise Refused(f"doStep at t = {current_time:.16g} discarded: {type(exc).__name__}: {exc}; the state "
                          f"is unchanged (time stays {self.time:.16g}): repeat the step once the inputs are "
                          "valid") from None
        self._uniform, self.steps, self._last_h, self.time = uniform, n, step_size, end
        return True

    def _refuse_step(self, current_time: float, step_size: float) -> None:
        """Raise :class:`Refused` with the first reason why ``doStep(current_time, step_size)`` cannot run."""
        if self.invalid:
            raise Refused(f"doStep at t = {current_time:.16g} discarded: {self.invalid}")
        if self.mode != STEPPING:
            raise Refused(f"{self.instance_name} is in {self.mode}: doStep is allowed only after "
                          "fmi2ExitInitializationMode and before fmi2Terminate")
        if not (step_size > 0.0 and math.isfinite(step_size)):
            raise Refused(f"communicationStepSize must be > 0 and finite, but was {step_size:.16g}")
        if abs(current_time - self.time) > self.TIME_TOL * max(1.0, abs(self.time)) \
                or not math.isfinite(current_time):
            raise Refused(f"Expected currentCommunicationPoint = {self.time:.16g} but was {current_time:.16g}")
        if not math.isfinite(current_time + step_size):
            raise Refused(f"currentCommunicationPoint + communicationStepSize = {current_time + step_size!r}")
        if self.stale:
            raise Refused(f"doStep at t = {current_time:.16g} discarded: the last value set for "
                          f"{_names(self.stale)} was refused and not set again")

    # ---------------------------------------------------------------- FMU state
    @fmi_call("fmi2GetFMUstate", lambda: FmuState("", "", 0, b"", "fmi2GetFMUstate failed (see its log)"))
    def _get_fmu_state(self):
        data = {"mode": self.mode, "values": self.values, "time": self.time, "start_time": self.start_time,
                "steps": self.steps, "last_h": self._last_h, "uniform": self._uniform, "invalid": self.invalid,
                "stale": sorted(self.stale), "last_outputs": dict(zip(self._t.output_names, self._last_outputs)),
                "internal": self._internal_state() if self.core is not None else None}
        return FmuState(self.modelName, self.guid, STATE_VERSION, json.dumps(data).encode())

    @fmi_call("fmi2SetFMUstate")
    def _set_fmu_state(self, state):
        if not isinstance(state, FmuState):
            raise Refused(f"not an FMU state of {self.modelName} but a {type(state).__name__}")
        if state.problem is not None:
            raise Refused(f"the state from fmi2DeSerializeFMUstate is invalid: {state.problem}")
        if (state.model, state.guid) != (self.modelName, self.guid):
            raise Refused(f"the state belongs to {state.model or '?'} (guid {state.guid}), not to "
                          f"{self.modelName} (guid {self.guid})")
        d = self._checked_state(state.payload)
        internal = d["internal"]
        if internal is None:
            core = None
        elif self.core is not None and all(self.values[n] == d["values"][n] for n in self._t.parameters):
            core = self.core                     # the same parameters: the same core
        else:
            core = self._build_core(d["values"])
        # everything is checked: restore
        self.values = d["values"]
        self.mode, self.time, self.start_time, self.steps = d["mode"], d["time"], d["start_time"], d["steps"]
        self._last_h, self._uniform, self.invalid = d["last_h"], d["uniform"], d["invalid"]
        self.stale = set(d["stale"])
        self._last_outputs = tuple(d["last_outputs"][name] for name in self._t.output_names)
        self.core = core
        if core is not None:
            self._restore_internal(core, internal)
        self._inputs_changed(None)

    def _checked_state(self, payload: bytes) -> dict:
        """The content of a state, every field checked against this FMU's tables (or :class:`Refused`)."""
        try:
            d = json.loads(payload)
            t = self._t
            keys = {"mode", "values", "time", "start_time", "steps", "last_h", "uniform", "invalid", "stale",
                    "last_outputs", "internal"}
            if not isinstance(d, dict) or set(d) != keys:
                raise ValueError(f"fields {sorted(d) if isinstance(d, dict) else type(d).__name__}, expected "
                                 f"{sorted(keys)}")
            if d["mode"] not in MODES:
                raise ValueError(f"unknown mode {d['mode']!r}")
            values = d["values"]
            if not isinstance(values, dict) or set(values) != set(self.values):
                raise ValueError("the variables do not match this FMU's")
            for name, value in values.items():
                var = t.by_name[name]
                values[name] = self._check_value(var, var.kind, value)
            for k in ("time", "start_time", "last_h"):
                if not isinstance(d[k], float | int) or not math.isfinite(d[k]):
                    raise ValueError(f"{k} = {d[k]!r}")
            if not isinstance(d["steps"], int) or not 0 <= d["steps"] <= 2**53 or not isinstance(d["uniform"], bool):
                raise ValueError(f"steps = {_int_text(d['steps'])}, uniform = {repr(d['uniform'])[:30]}")
            if d["uniform"] and d["time"] != _step_time(d["start_time"], d["steps"], d["last_h"]):
                # doStep's own time while the step size is constant
                raise ValueError(f"time = {d['time']!r} is not start_time + steps * last_h = {d['start_time']!r} + "
                                 f"{d['steps']} * {d['last_h']!r}")
            if d["invalid"] is not None and not isinstance(d["invalid"], str):
                raise ValueError(f"invalid = {d['invalid']!r}")
            if not isinstance(d["stale"], list) or not set(d["stale"]) <= set(self.values):
                raise ValueError(f"stale = {d['stale']!r}")
            last = d["last_outputs"]
            if not isinstance(last, dict) or set(last) != set(t.output_names) or not all(
                    isinstance(v, bool) if t.by_name[n].kind is bool else type(v) is float for n, v in last.items()):
                raise ValueError("last_outputs do not match this FMU's outputs (names and floats, Booleans)")
            initialized = d["mode"] in (STEPPING, TERMINATED) and d["invalid"] is None
            if (d["internal"] is None) == initialized:
                raise ValueError(f"internal state {'missing' if initialized else 'present'} in {d['mode']}")
            if initialized:
                d["internal"] = self._check_internal(d["internal"])
        except Refused as exc:
            raise Refused(f"the state is invalid: {exc}") from None
        except (ValueError, TypeError, KeyError, AttributeError, RecursionError, OverflowError) as exc:
            raise Refused(f"the state is invalid: {type(exc).__name__}: {exc}") from None
        return d

    # fmi2SerializeFMUstate and fmi2DeSerializeFMUstate (pythonfmu calls them on the class)
    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    def _internal_state(self):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _check_internal(self, internal):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _restore_internal(self, core, internal) -> None:  # pragma: no cover - subclasses override
        raise NotImplementedError

    # ---------------------------------------------------------------- model description
    def to_xml(self, model_options=None):
        """The model description of the declaration (:func:`~fmu_common.model_description.fmi2_description`:
        pythonfmu's part and exact start values, units, ranges, dependencies, InitialUnknowns, DefaultExperiment,
        the deterministic GUID); ``model_options``: capability flags over the declaration's."""
        decl = self.declaration()
        if model_options:
            decl = dataclasses.replace(decl, options={**decl.options, **model_options})
        now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        return fmi2_description(decl, self.modelName, f"PythonFMU {PYTHONFMU_VERSION}", now)


def _unused(*_):  # pragma: no cover - pythonfmu's per-variable accessors are never called
    raise Refused("pythonfmu's per-variable accessors are not used by these slaves")


def _vector_getter(names: tuple):
    """``f(values) -> (values[names[0]], ..)``, a tuple also for one name."""
    if len(names) == 1:
        key = names[0]
        return lambda values: (values[key],)
    return itemgetter(*names)


def _list_getter(positions: tuple, size: int):
    """``f(values) -> [values[i] for i in positions]`` for a sequence of ``size`` values (the list pythonfmu's
    C++ reads: ``list`` itself where ``positions`` are all of them in order; itemgetter returns a bare value
    for one position)."""
    if positions == tuple(range(size)):
        return list
    if not positions:
        return lambda values: []
    if len(positions) == 1:
        i = positions[0]
        return lambda values: [values[i]]
    get = itemgetter(*positions)
    return lambda values: list(get(values))


_MAX_CACHED = 256   # distinct sets of value references remembered per class and call


@dataclass(frozen=True)
class _Tables:
    """What every instance of a slave class looks up (value references are positions in ``VARIABLES``).

    ``readers`` and ``writers`` remember, per set of value references a host passes, what
    :meth:`output_reader` and :meth:`settable_names` found (at most :data:`_MAX_CACHED` each).
    """

    by_vr: dict
    by_name: dict
    real_outputs: dict          # vr -> position among the outputs, of the Real outputs
    settable_reals: dict        # mode -> {vr: name} of the Reals that may be set in that mode
    output_names: tuple         # the outputs in the order of VARIABLES (that of _all_outputs)
    output_index: dict          # output name -> its position in output_names
    parameters: tuple
    cls_name: str
    readers: dict = field(default_factory=dict)      # tuple of vrs -> reader, or None
    writers: dict = field(default_factory=dict)      # (mode, tuple of vrs) -> names, or None
    vectors: dict = field(default_factory=dict)      # base name -> getter of its entries (vector_getter)

    def vector_getter(self, name: str):
        """``f(values) -> tuple`` of the declared entries ``name[1] .. name[n]`` (KeyError for no such vector)."""
        try:
            return self.vectors[name]
        except KeyError:
            pass
        names = []
        while f"{name}[{len(names) + 1}]" in self.by_name:
            names.append(f"{name}[{len(names) + 1}]")
        if not names:
            raise KeyError(f"{self.cls_name} declares no vector {name}[1..n]")
        get = self.vectors[name] = _vector_getter(tuple(names))
        return get

    def output_reader(self, vrs):
        """``f(outputs) -> list`` of the Real outputs ``vrs`` from the tuple of all outputs, or None if
        some reference is not a Real output (then the call takes the checked path)."""
        try:
            key = tuple(vrs)
            return self.readers[key]
        except KeyError:
            pass
        except TypeError:                 # unhashable or not iterable: the checked path says why
            return None
        try:
            read = _list_getter(tuple(self.real_outputs[vr] for vr in key), len(self.output_names))
        except (KeyError, TypeError):
            read = None
        if len(self.readers) < _MAX_CACHED:
            self.readers[key] = read
        return read

    def settable_names(self, mode: str, vrs):
        """The names of the Reals ``vrs`` if every one may be set in ``mode``, else None."""
        try:
            key = (mode, tuple(vrs))
            return self.writers[key]
        except KeyError:
            pass
        except TypeError:
            return None
        table = self.settable_reals[mode]
        try:
            names = tuple(table[vr] for vr in key[1])
        except (KeyError, TypeError):
            names = None
        if len(self.writers) < _MAX_CACHED:
            self.writers[key] = names
        return names

    @classmethod
    def of(cls, slave_cls) -> _Tables:
        tables = SlaveBase._tables_of.get(slave_cls)
        if tables is None:
            by_vr = dict(enumerate(slave_cls.VARIABLES))
            outputs = tuple(v.name for v in slave_cls.VARIABLES if v.causality == "output")
            position = {name: i for i, name in enumerate(outputs)}
            tables = SlaveBase._tables_of[slave_cls] = cls(
                by_vr=by_vr, by_name={v.name: v for v in slave_cls.VARIABLES},
                real_outputs={vr: position[v.name] for vr, v in by_vr.items()
                              if v.kind is float and v.causality == "output"},
                # the fast path of fmi2SetReal: not a tunable parameter in step mode (that rebuilds the core)
                settable_reals={m: {vr: v.name for vr, v in by_vr.items()
                                    if v.kind is float and m in _SETTABLE_IN[v.causality]} for m in MODES},
                output_names=outputs, output_index=position,
                parameters=tuple(v.name for v in slave_cls.VARIABLES if v.causality == "parameter"),
                cls_name=slave_cls.__name__)
        return tables

    def guid(self) -> str:
        """The FMU's GUID (:func:`~fmu_common.model_description.fmu_guid` of its model name and variables)."""
        return fmu_guid(self.cls_name, tuple(self.by_vr.values()))
