"""A fixed-step co-simulation master over FMPy, shaped like libcosim: structure, algorithm, execution and
observation apart.

Holds :class:`Unit`, :class:`Connection` and :class:`System` (the structure, plain data, checked without
instantiating anything), :class:`ExchangePlan` (what one communication point does), the algorithms
(:class:`GaussSeidel`, :class:`Jacobi`, registered in :data:`ALGORITHMS`), :class:`CoSimulation` (execution),
:class:`Event` (timed events) and the errors. The call order of a run, the orderings and the error reports:
``docs/cosim.md``.

Imports: :mod:`cosim.fmu`, :mod:`cosim.native_exchange`, :mod:`cosim.results`, :mod:`fmu_common.xp`, FMPy, numpy.
"""
from __future__ import annotations

import ctypes
import graphlib
import math
import numbers
import re
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from operator import itemgetter
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2ValueReference

from fmu_common.xp import MATH

from .fmu import STATUS, FMICallException, FmuLoadError, FmuUnit, read_description
from .native_exchange import (DO_STEP_FAILED, NO_FAILURE, OP_GET, OP_SET, OP_SET_GATHERED, NativeExchange, NativeOp,
                              function_address, unavailable)
from .results import MAX_STEPS, MemoryRecorder, Observer, RunInterrupted, StopRequest, observing

__all__ = ["Unit", "Connection", "System", "UnitWarning", "StartWarning", "Event", "event_step", "event_problems",
           "ExchangePlan", "Algorithm", "GaussSeidel", "Jacobi", "ALGORITHMS",
           "CoSimulation", "StopRequest", "ConfigurationError", "AlgebraicLoopError", "SimulationError",
           "RunInterrupted", "RawCalls", "raw_calls", "make_plan", "read_descriptions", "MAX_STEPS", "STATUS"]

FMI2_WARNING, FMI2_FATAL = 1, 4


class ConfigurationError(ValueError):
    """The system is not well formed; ``problems`` lists every problem found."""

    def __init__(self, problems):
        self.problems = list(problems)
        sep = "\n  " if len(self.problems) > 1 else " "
        super().__init__("invalid system:" + sep + sep.join(self.problems))


class AlgebraicLoopError(ConfigurationError):
    """Direct-feedthrough connections form a loop; ``loop`` lists its connections."""

    def __init__(self, loop):
        self.loop = list(loop)
        super().__init__([f"algebraic loop through direct feedthrough: {' -> '.join(self.loop)}"])


class SimulationError(RuntimeError):
    """One or more units failed an FMI call; ``failures`` maps unit -> message."""

    def __init__(self, what: str, failures: dict):
        self.failures = dict(failures)
        lines = [f"{u}: {m}" for u, m in self.failures.items()]
        super().__init__(f"{what}:\n  " + "\n  ".join(lines))


@dataclass(frozen=True)
class Unit:
    """One FMU instance: a name, the FMU file and the values to set before initialisation."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)


class UnitWarning(UserWarning):
    """A connection between a variable that declares a unit and one that declares none (accepted)."""


class StartWarning(UserWarning):
    """A unit logged a warning during start-up (e.g. the controller: the tip does not start on the reference)."""


@dataclass(frozen=True)
class Connection:
    """``start_unit.start_var -> end_unit.end_var``.

    ``check_units=False`` connects variables that declare different units (``"N.m"`` to ``"1"``,
    say, for a unit of a third party whose values are compatible): the master then compares
    only their types. A side that declares no unit is always accepted, with a :class:`UnitWarning`.
    """

    start_unit: str
    start_var: str
    end_unit: str
    end_var: str
    check_units: bool = True

    def __str__(self) -> str:
        return f"{self.start_unit}.{self.start_var} -> {self.end_unit}.{self.end_var}"


@dataclass(frozen=True)
class Event:
    """Set ``unit.variable = value`` at ``time``: before the step that starts at the first communication
    point ``t_n >= time`` (ecos's scenario files; ``python -m cosim run --event TIME:UNIT.NAME=VALUE``).

    The variable must be an input no connection drives, or a parameter the FMU declares ``tunable``
    (FMI 2.0 allows no other variable to be set after initialisation).
    """

    time: float
    unit: str
    variable: str
    value: object

    def __str__(self) -> str:
        return f"{self.time:g}:{self.unit}.{self.variable}={self.value!r}"


EVENT_TOLERANCE = 1e-9        # in steps: an event this close after a communication point is applied there


def event_step(time, t0, h, xp=MATH):
    """``n`` of the step before which an event at ``time`` is applied: the first communication point
    ``t_n = t0 + n h >= time`` (``time`` up to :data:`EVENT_TOLERANCE` steps after ``t_n`` counts as ``t_n``),
    ``max(0, ceil((time - t0) / h - EVENT_TOLERANCE))`` as a float; ``xp``: the namespace (the tracer writes it
    as the C of the signal sources, :mod:`arm_app.sources`)."""
    x = (time - t0) / h - EVENT_TOLERANCE
    return xp.maximum(0.0, -((-x) // 1.0))


def event_problems(events, system: System, mds: dict) -> list[str]:
    """Why each event cannot be applied (an empty list when all can)."""
    problems = []
    driven = {(c.end_unit, c.end_var) for c in system.connections}
    for e in events:
        where = f"event {e}"
        if not (isinstance(e.time, (int, float)) and math.isfinite(e.time)):
            problems.append(f"{where}: time {e.time!r} is not a finite number")
            continue
        if e.unit not in mds:
            problems.append(f"{where}: no unit {e.unit!r}")
            continue
        v = {x.name: x for x in mds[e.unit].modelVariables}.get(e.variable)
        if v is None:
            problems.append(f"{where}: no variable {e.variable!r} in unit {e.unit!r}")
        elif v.causality == "input" and (e.unit, e.variable) in driven:
            problems.append(f"{where}: {e.unit}.{e.variable} is driven by a connection")
        elif not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
            problems.append(f"{where}: {e.unit}.{e.variable} is a {v.variability} {v.causality}; only inputs "
                            f"and tunable parameters can be set during a run")
        else:
            why = _value_problem(v, e.value)
            if why:
                problems.append(f"{where}: {why}")
    return problems


def read_descriptions(units) -> tuple[dict, list[str]]:
    """The model descriptions of ``units`` by name, and a problem per unit whose FMU cannot be read."""
    mds, problems = {}, []
    for u in units:
        try:
            mds[u.name] = read_description(u.fmu)
        except FmuLoadError as exc:
            problems.append(f"unit {u.name!r}: {exc}")
    return mds, problems


_INT32 = (-2**31, 2**31 - 1)


def _value_problem(v, value) -> str | None:
    """Why ``value`` cannot be set on the variable ``v`` (None if it can): its type, the 32-bit range of
    an Integer, and the ``min``/``max`` the model description declares."""
    number = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if v.type == "Real" and not number:
        return f"{value!r} is not a Real"
    if v.type in ("Integer", "Enumeration"):
        if not number or not math.isfinite(value) or int(value) != value:
            return f"{value!r} is not an {v.type}"
        if not _INT32[0] <= value <= _INT32[1]:
            return f"{value!r} is outside the 32-bit range of an {v.type}"
    if v.type == "Boolean" and not isinstance(value, (bool, np.bool_)):
        return f"{value!r} is not a Boolean (true or false)"
    if v.type == "String" and not isinstance(value, str):
        return f"{value!r} is not a String"
    if number and v.type != "Boolean":
        for bound, bad, word in ((v.min, lambda b: value < b, "below the declared min"),
                                 (v.max, lambda b: value > b, "above the declared max")):
            if bound is not None and bad(float(bound)):
                return f"{value!r} is {word} {bound}"
    return None


@dataclass(frozen=True)
class System:
    """Units and connections (structure only). :meth:`check` lists what is wrong with it."""

    units: tuple
    connections: tuple

    def unit(self, name: str) -> Unit:
        for u in self.units:
            if u.name == name:
                return u
        raise KeyError(name)

    def replace_unit(self, name: str, **changes) -> System:
        """A copy with unit ``name`` changed (e.g. ``fmu=`` another FMU of the same interface)."""
        self.unit(name)
        return replace(self, units=tuple(replace(u, **changes) if u.name == name else u for u in self.units))

    def descriptions(self) -> dict:
        """The model descriptions by unit name (raises :class:`ConfigurationError` if one cannot be read)."""
        mds, problems = read_descriptions(self.units)
        if problems:
            raise ConfigurationError(problems)
        return mds

    # ------------------------------------------------------------------ checks
    def check(self, mds: dict | None = None) -> list[str]:
        """Every problem of the system, as messages naming the unit, variable or connection.

        Parameters
        ----------
        mds : dict, optional
            Model descriptions by unit name. Without them they are read here, and
            an FMU that cannot be read is one of the problems; a unit missing
            from a given ``mds`` is skipped.

        Returns
        -------
        list of str
            Empty when the system can run: unique unit names, readable FMUs,
            parameters that exist, may be set and have values of their type,
            connections from an output to an input of the same type and unit,
            each input driven at most once, every input connected or with a
            start value, and no loop of direct-feedthrough connections.
        """
        problems = []
        names = [u.name for u in self.units]
        for n in sorted({n for n in names if names.count(n) > 1}):
            problems.append(f"unit name {n!r} is used more than once")
        if mds is None:
            mds, problems_reading = read_descriptions(self.units)
            problems += problems_reading
        variables = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
        for u in self.units:
            if u.name in variables:
                problems += self._parameter_problems(u, variables[u.name])
        driven = {}
        for c in self.connections:
            found = self._connection_problems(c, names, variables)
            problems += found
            if found or any(u not in variables for u in (c.start_unit, c.end_unit)):
                continue
            key = (c.end_unit, c.end_var)
            if key in driven:
                problems.append(f"connection {c}: {c.end_unit}.{c.end_var} is already driven by {driven[key]}")
            else:
                driven[key] = c
        for n, vs in variables.items():
            for v in vs.values():
                if v.causality == "input" and (n, v.name) not in driven and v.start is None \
                        and v.name not in self.unit(n).parameters:
                    problems.append(f"unit {n!r}: input {v.name!r} is not connected and has no start value")
        if not problems:
            try:
                self.order(mds)
            except AlgebraicLoopError as exc:
                problems += exc.problems
        return problems

    @staticmethod
    def _parameter_problems(u: Unit, variables: dict) -> list[str]:
        problems = []
        for p, value in u.parameters.items():
            v = variables.get(p)
            if v is None:
                problems.append(f"unit {u.name!r}: no variable {p!r} in {Path(u.fmu).name}")
            elif v.causality not in ("parameter", "input") or v.variability == "constant":
                problems.append(f"unit {u.name!r}: {p!r} is a {v.variability} {v.causality}, it cannot be set")
            else:
                why = _value_problem(v, value)
                if why:
                    problems.append(f"unit {u.name!r}: {p} = {why}")
        return problems

    @staticmethod
    def _connection_problems(c: Connection, names, variables) -> list[str]:
        problems = []
        for unit, var, want in ((c.start_unit, c.start_var, "output"), (c.end_unit, c.end_var, "input")):
            if unit not in variables:
                if unit not in names:
                    problems.append(f"connection {c}: unknown unit {unit!r}")
                continue
            v = variables[unit].get(var)
            if v is None:
                problems.append(f"connection {c}: no variable {var!r} in unit {unit!r}")
            elif v.causality != want:
                problems.append(f"connection {c}: {unit}.{var} is a {v.causality}, expected an {want}")
        if problems or any(u not in variables for u in (c.start_unit, c.end_unit)):
            return problems
        s, e = variables[c.start_unit][c.start_var], variables[c.end_unit][c.end_var]
        if s.type != e.type:
            problems.append(f"connection {c}: type {s.type} does not match {e.type}")
        if c.check_units and s.unit and e.unit and s.unit != e.unit:
            problems.append(f"connection {c}: unit {s.unit} does not match {e.unit}; if the values are "
                            f"compatible, connect with Connection(..., check_units=False)")
        return problems

    def unit_warnings(self, mds: dict | None = None) -> list[str]:
        """The connections accepted although one side declares no unit, one message each.

        Parameters
        ----------
        mds : dict, optional
            Model descriptions by unit name (read here without them).

        Returns
        -------
        list of str
            ``"connection A.x -> B.y: B.y declares no unit (A.x is N.m)"`` for each such
            connection with ``check_units`` on; :class:`CoSimulation` issues them as
            :class:`UnitWarning`.
        """
        mds = self.descriptions() if mds is None else mds
        variables = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
        out = []
        for c in self.connections:
            s = variables.get(c.start_unit, {}).get(c.start_var)
            e = variables.get(c.end_unit, {}).get(c.end_var)
            if not c.check_units or s is None or e is None or bool(s.unit) == bool(e.unit):
                continue
            (none, other, unit) = ((f"{c.end_unit}.{c.end_var}", f"{c.start_unit}.{c.start_var}", s.unit)
                                   if s.unit else (f"{c.start_unit}.{c.start_var}", f"{c.end_unit}.{c.end_var}",
                                                   e.unit))
            out.append(f"connection {c}: {none} declares no unit ({other} is {unit}); connected as {unit}")
        return out

    # ------------------------------------------------------------------ building
    def _names(self, ref: str) -> tuple[str, list[str]]:
        """``"unit.var"`` -> the unit and its variables: ``[var]`` if the FMU has ``var``, else the vector
        ``var[1], var[2], ...`` in index order (:class:`ConfigurationError` if neither)."""
        unit, dot, var = ref.partition(".")
        if not dot or not var:
            raise ConfigurationError([f"{ref!r}: expected UNIT.VARIABLE"])
        try:
            fmu = self.unit(unit).fmu
        except KeyError:
            raise ConfigurationError([f"{ref!r}: no unit {unit!r} (units: "
                                      f"{', '.join(u.name for u in self.units)})"]) from None
        mds, problems = read_descriptions([self.unit(unit)])
        if problems:
            raise ConfigurationError(problems)
        names = [v.name for v in mds[unit].modelVariables]
        if var in names:
            return unit, [var]
        indexed = sorted((int(m.group(1)), n) for n in names
                          for m in [re.fullmatch(re.escape(var) + r"\[(\d+)\]", n)] if m)
        if not indexed:
            raise ConfigurationError([f"{ref!r}: no variable {var!r} nor {var}[1], {var}[2], ... in {Path(fmu).name}"])
        return unit, [n for _, n in indexed]

    def connect(self, start: str, end: str, check_units: bool = True) -> System:
        """A copy with ``start`` connected to ``end``, element by element for vectors.

        Parameters
        ----------
        start, end : str
            ``"UNIT.VARIABLE"``: a scalar (``"controller.tau[2]"``) or the name of a vector whose
            elements are ``NAME[1]``, ``NAME[2]``, ... (``"controller.tau"``), of equal lengths.
        check_units : bool
            Passed to every :class:`Connection` made.

        Returns
        -------
        System
            With the new connections appended (:meth:`check` still decides whether it can run).

        Raises
        ------
        ConfigurationError
            A unit or variable that does not exist, or vectors of different lengths.
        """
        su, sv = self._names(start)
        eu, ev = self._names(end)
        if len(sv) != len(ev):
            raise ConfigurationError([f"cannot connect {start} ({len(sv)} elements) to {end} ({len(ev)} elements)"])
        new = tuple(Connection(su, a, eu, b, check_units) for a, b in zip(sv, ev))
        return replace(self, connections=self.connections + new)

    def insert(self, unit: Unit, start: str, end: str, input: str, output: str,
               check_units: bool = True) -> System:
        """A copy with ``unit`` inserted into the connections ``start -> end``: ``start -> unit.input``
        and ``unit.output -> end``, element by element for vectors (a filter between controller and plant).

        Parameters
        ----------
        unit : Unit
            The unit to insert (its name must be new).
        start, end : str
            ``"UNIT.VARIABLE"`` (scalar or vector name) of connections the system has, one per element.
        input, output : str
            The inserted unit's input and output variables (scalar or vector names).
        check_units : bool
            Passed to the two new connections of every element.

        Returns
        -------
        System

        Raises
        ------
        ConfigurationError
            A name that does not exist, a connection ``start -> end`` the system does not have,
            or vectors of different lengths.
        """
        if unit.name in {u.name for u in self.units}:
            raise ConfigurationError([f"unit name {unit.name!r} is already used"])
        su, sv = self._names(start)
        eu, ev = self._names(end)
        if len(sv) != len(ev):
            raise ConfigurationError([f"cannot insert between {start} ({len(sv)} elements) and {end} "
                                      f"({len(ev)} elements)"])
        wanted = {(su, a, eu, b) for a, b in zip(sv, ev)}
        have = {(c.start_unit, c.start_var, c.end_unit, c.end_var) for c in self.connections}
        missing = sorted(wanted - have)
        if missing:
            raise ConfigurationError([f"no connection {a}.{b} -> {c}.{d} to insert {unit.name!r} into"
                                      for a, b, c, d in missing])
        kept = tuple(c for c in self.connections
                     if (c.start_unit, c.start_var, c.end_unit, c.end_var) not in wanted)
        grown = replace(self, units=self.units + (unit,), connections=kept)
        return grown.connect(start, f"{unit.name}.{input}", check_units).connect(
            f"{unit.name}.{output}", end, check_units)

    @staticmethod
    def feedthrough(mds) -> set:
        """``(unit, input)`` pairs on which some output of the unit depends directly."""
        out = set()
        for n, md in mds.items():
            inputs = {v.name for v in md.modelVariables if v.causality == "input"}
            for unknown in md.outputs:
                deps = unknown.dependencies
                if deps is None:              # not declared: depends on everything
                    out |= {(n, i) for i in inputs}
                else:
                    out |= {(n, d.name) for d in deps if d.name in inputs}
        return out

    def order(self, mds) -> list[str]:
        """Units in topological order of the direct-feedthrough connections (``graphlib``).

        Raises
        ------
        AlgebraicLoopError
            Naming the connections of a loop (from ``graphlib.CycleError``'s cycle).
        """
        ft = self.feedthrough(mds)
        predecessors = {u.name: set() for u in self.units}
        why = {}
        for c in self.connections:
            if (c.end_unit, c.end_var) in ft:
                predecessors[c.end_unit].add(c.start_unit)
                why.setdefault((c.start_unit, c.end_unit), c)
        try:
            return list(graphlib.TopologicalSorter(predecessors).static_order())
        except graphlib.CycleError as exc:
            cycle = exc.args[1]              # each node feeds the next; the first is repeated last
            raise AlgebraicLoopError([str(why[a, b]) for a, b in zip(cycle, cycle[1:])]) from None


# ---------------------------------------------------------------------------- the exchange plan
@dataclass(frozen=True)
class Operation:
    """One FMI call of the exchange on one unit: ``call()`` reads outputs or sets inputs."""

    unit: str
    what: str                        # "reading outputs" or "setting inputs"
    call: Callable[[], None]
    native: NativeOp | None = None   # the same call for the compiled loop (None: Python only)
    function: str = ""               # the FMI function called ("fmi2GetReal", "fmi2SetReal")


@dataclass(frozen=True)
class RawCalls:
    """The three calls of the loop on one instance as bare ctypes functions of the FMU's library.

    FMPy's ``FMU2Slave`` methods add a Python frame, a table lookup and a status
    check in Python to every call (about 1 µs); the loop calls the library's
    ``fmi2GetReal``, ``fmi2SetReal`` and ``fmi2DoStep`` directly with ctypes
    arguments made once, and checks the status itself as FMPy does (above
    ``fmi2Warning`` raises :class:`fmpy.fmi1.FMICallException`).
    """

    component: ctypes.c_void_p
    get_real: Callable      # (component, vr array, nvr, double pointer) -> status
    set_real: Callable      # (component, vr array, nvr, double pointer) -> status
    do_step: Callable       # (component, t, h, noSetFMUStatePriorToCurrentPoint) -> status


def raw_calls(unit: FmuUnit) -> RawCalls:
    """The :class:`RawCalls` of an instantiated ``unit`` (FMPy's ``dll`` and ``component``)."""
    if hasattr(unit, "raw_calls"):       # an FMI 3.0 unit: its calls reach the arrays behind the scalars
        return RawCalls(*unit.raw_calls())
    dll = unit.fmu.dll
    get, put, step = dll["fmi2GetReal"], dll["fmi2SetReal"], dll["fmi2DoStep"]
    for f in (get, put):           # every argument is passed as a ready ctypes object
        f.argtypes, f.restype = None, ctypes.c_int
    step.argtypes, step.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int], ctypes.c_int
    return RawCalls(ctypes.c_void_p(unit.fmu.component), get, put, step)


@dataclass(frozen=True)
class ExchangePlan:
    """Everything one communication point needs, computed once per run.

    ``values`` is one flat buffer of doubles holding every output read in the
    exchange: each unit's ``fmi2GetReal`` writes its outputs straight into its
    slice, each unit's ``fmi2SetReal`` takes its inputs from their sources'
    positions in it (a pointer into the buffer when the sources are contiguous
    and in order, else gathered into the unit's input array). A recorded input is
    the value of the output that drives it (the value set), or its constant start
    or parameter value.

    Attributes
    ----------
    units : dict
        Unit name -> instantiated :class:`cosim.fmu.FmuUnit`.
    order : tuple of str
        Units in topological order of the direct-feedthrough connections.
    reads : dict
        Unit -> :class:`Operation` reading its outputs into ``values``.
    feedthrough_writes : dict
        Unit -> :class:`Operation` setting its inputs on which an output depends directly.
    delayed_writes : dict
        Unit -> :class:`Operation` setting its other inputs (no output depends on them).
    raw : dict
        Unit -> its :class:`RawCalls`, in ``order``: ``fmi2DoStep`` is called in this order.
    values : ctypes array of double
        The shared buffer.
    recorded : callable
        Returns the recorded values, in the order of the recorded names: a numpy view
        of the buffer when they are one contiguous slice of it (valid until the next
        exchange; observers copy what they keep), else a tuple.
    recorded_slots : tuple of int
        The indices into ``values`` that ``recorded`` reads.
    """

    units: dict
    order: tuple
    reads: dict
    feedthrough_writes: dict
    delayed_writes: dict
    raw: dict
    values: ctypes.Array
    recorded: Callable[[], Sequence[float]]
    recorded_slots: tuple

    def run(self, operations: Sequence[Operation]) -> None:
        """Perform ``operations`` in order; a failed call raises :class:`SimulationError` naming its unit."""
        op = None
        try:
            for op in operations:
                op.call()
        except FMICallException as exc:
            raise self.operation_error(op, exc) from None

    def step(self, t: float, h: float) -> None:
        """``fmi2DoStep(t, h)`` on every unit; the failures of all units are raised together."""
        statuses = [r.do_step(r.component, t, h, 1) for r in self.raw.values()]
        if max(statuses) > FMI2_WARNING:
            raise self.step_error(t, statuses)

    def step_error(self, t: float, statuses: Sequence[int]) -> SimulationError:
        """The :class:`SimulationError` of a ``doStep`` round at ``t`` with these statuses (unit order)."""
        failures = {name: describe(self.units[name], FMICallException("fmi2DoStep", status), t)
                    for name, status in zip(self.raw, statuses) if status > FMI2_WARNING}
        return SimulationError(f"doStep at t = {t:.16g} failed", failures)

    def operation_error(self, op: Operation, exc: FMICallException) -> SimulationError:
        """The :class:`SimulationError` of operation ``op``'s failed call ``exc``."""
        return SimulationError(f"{op.what} failed", {op.unit: describe(self.units[op.unit], exc)})

    def native(self, operations: Sequence[Operation]) -> NativeExchange | None:
        """This plan's steps followed by ``operations``, bound to the compiled loop; None if an operation
        has no native form or the loop is not available here (:func:`cosim.native_exchange.unavailable`)."""
        raw = list(self.raw.values())
        if unavailable() or any(op.native is None for op in operations) or \
                any(function_address(f) is None for r in raw for f in (r.get_real, r.set_real, r.do_step)):
            return None
        index = {name: i for i, name in enumerate(self.raw)}
        python = all((self.units[n].md.generationTool or "").startswith("PythonFMU") for n in self.raw)
        return NativeExchange(raw, [(index[op.unit], op.native) for op in operations], self.values,
                              self.recorded_slots, hold_gil=python)


def _pointer(buffer: ctypes.Array, index: int):
    """A ``double*`` to ``buffer[index]`` (the buffer must outlive it: the plan holds both)."""
    return ctypes.cast(ctypes.addressof(buffer) + index * ctypes.sizeof(ctypes.c_double),
                       ctypes.POINTER(ctypes.c_double))


def _getter(indices: Sequence[int]) -> Callable:
    """``f(values) -> tuple of values[i]`` (itemgetter returns a bare value for one index)."""
    if len(indices) == 1:
        i = indices[0]
        return lambda values: (values[i],)
    return itemgetter(*indices)


def _read_op(unit: FmuUnit, raw: RawCalls, names, values: ctypes.Array, start: int) -> Operation:
    vrs = unit.vr(names)
    n = len(vrs)
    get, component, refs = raw.get_real, raw.component, (fmi2ValueReference * n)(*vrs)
    size, dest = ctypes.c_size_t(n), _pointer(values, start)

    def call():
        status = get(component, refs, size, dest)
        if status > FMI2_WARNING:
            raise FMICallException("fmi2GetReal", status)
    return Operation(unit.name, "reading outputs", call, NativeOp(OP_GET, refs, start), "fmi2GetReal")


def _write_op(unit: FmuUnit, raw: RawCalls, targets: list[str], sources: list[int], values: ctypes.Array) \
        -> Operation:
    vrs = unit.vr(targets)
    n = len(vrs)
    put, component, refs, size = raw.set_real, raw.component, (fmi2ValueReference * n)(*vrs), ctypes.c_size_t(n)
    if list(sources) == list(range(sources[0], sources[0] + n)):     # a slice of the buffer: no copy
        src = _pointer(values, sources[0])

        def call():
            status = put(component, refs, size, src)
            if status > FMI2_WARNING:
                raise FMICallException("fmi2SetReal", status)
        native = NativeOp(OP_SET, refs, sources[0])
    else:
        inputs, gather = (ctypes.c_double * n)(), _getter(sources)

        def call():
            inputs[:] = gather(values)
            status = put(component, refs, size, inputs)
            if status > FMI2_WARNING:
                raise FMICallException("fmi2SetReal", status)
        native = NativeOp(OP_SET_GATHERED, refs, sources=tuple(sources), scratch=inputs)
    return Operation(unit.name, "setting inputs", call, native, "fmi2SetReal")


def make_plan(system: System, units: dict, order, feedthrough: set, record: Sequence[str]) -> ExchangePlan:
    """The :class:`ExchangePlan` of ``system`` over instantiated ``units`` (value references resolved once)."""
    slots: dict[tuple[str, str], int] = {}       # (unit, output) -> index in values
    outputs = {n: [] for n in order}
    for unit, var in [(c.start_unit, c.start_var) for c in system.connections] + \
            [tuple(r.split(".", 1)) for r in record]:
        if units[unit].variable(var).causality == "output" and var not in outputs[unit]:
            outputs[unit].append(var)
    for n in order:
        for var in outputs[n]:
            slots[n, var] = len(slots)
    driver = {(c.end_unit, c.end_var): slots[c.start_unit, c.start_var] for c in system.connections}
    constants = []
    recorded = []
    for r in record:
        unit, var = r.split(".", 1)
        key = (unit, var)
        if key not in slots and key not in driver:     # an unconnected input: its constant value
            slots[key] = len(slots)
            v = units[unit].variable(var)
            constants.append((slots[key], float(system.unit(unit).parameters.get(
                var, v.start if v.start is not None else math.nan))))
        recorded.append(slots[key] if key in slots else driver[key])
    values = (ctypes.c_double * max(len(slots), 1))()
    for i, value in constants:
        values[i] = value
    raw = {n: raw_calls(units[n]) for n in order}
    reads = {n: _read_op(units[n], raw[n], outputs[n], values, slots[n, outputs[n][0]]) for n in order if outputs[n]}
    groups = {n: ([], []) for n in order}, {n: ([], []) for n in order}
    for c in system.connections:
        targets, sources = groups[(c.end_unit, c.end_var) not in feedthrough][c.end_unit]
        targets.append(c.end_var)
        sources.append(driver[c.end_unit, c.end_var])
    ft_writes, delayed = ({n: _write_op(units[n], raw[n], t, s, values) for n, (t, s) in g.items() if t}
                          for g in groups)
    if recorded and recorded == list(range(recorded[0], recorded[0] + len(recorded))):
        view = np.frombuffer(values, dtype=np.float64)[recorded[0]:recorded[0] + len(recorded)]

        def get_recorded():
            return view
    else:
        get = _getter(recorded) if recorded else (lambda values: ())

        def get_recorded():
            return get(values)
    return ExchangePlan(units=units, order=tuple(order), reads=reads, feedthrough_writes=ft_writes,
                        delayed_writes=delayed, raw=raw, values=values, recorded=get_recorded,
                        recorded_slots=tuple(recorded))


def describe(unit: FmuUnit, exc: FMICallException, t=None) -> str:
    """The failure of ``unit``'s call: function, status, time and the unit's last logged errors.

    A unit that returned ``fmi2Fatal`` is marked abandoned here (no further call on it).
    """
    if getattr(exc, "status", None) == FMI2_FATAL:
        unit.abandon()
    msgs = unit.errors()
    at = f" at t = {t:.16g}" if t is not None else ""
    gone = "; the instance is abandoned (no call is allowed after fmi2Fatal)" if unit.abandoned else ""
    return f"{str(exc).rstrip('.')}{at}" + (f": {'; '.join(msgs[-3:])}" if msgs else "") + gone


# ---------------------------------------------------------------------------- algorithms
class Algorithm:
    """How a communication point is reached: step every unit, then exchange over the plan.

    A subclass defines :meth:`sequence`, the order of the exchange's operations
    (prepared once per run); the default :meth:`initialize` propagates the initial
    outputs in topological order, whatever the algorithm, so that every unit starts
    from consistent inputs.
    """

    name = "algorithm"

    def prepare(self, plan: ExchangePlan) -> None:
        self._plan = plan
        self._initial = _propagation(plan)
        self.exchange = self.sequence(plan)

    def native(self) -> NativeExchange | None:
        """The prepared steps and exchange bound to the compiled loop (:mod:`cosim.native_exchange`),
        or None where the Python loop must run them: the loop is not available, an operation has no
        native form, or a subclass overrides :meth:`step` (its step is Python code)."""
        return self._plan.native(self.exchange) if self.standard_step else None

    @property
    def standard_step(self) -> bool:
        """Whether :meth:`step` is this class's: a subclass's own step is Python code the compiled loop
        cannot run."""
        return type(self).step is Algorithm.step

    def sequence(self, plan: ExchangePlan) -> list[Operation]:
        raise NotImplementedError

    def initialize(self) -> None:
        self._plan.run(self._initial)

    def step(self, t: float, h: float) -> None:
        """Advance every unit over ``[t, t + h]`` and exchange the values of ``t + h``."""
        self._plan.step(t, h)
        self._plan.run(self.exchange)


def _propagation(plan: ExchangePlan) -> list[Operation]:
    """Feedthrough inputs set, then outputs read, unit by unit in topological order; other inputs last."""
    ops = []
    for n in plan.order:
        ops += [table[n] for table in (plan.feedthrough_writes, plan.reads) if n in table]
    return ops + list(plan.delayed_writes.values())


class GaussSeidel(Algorithm):
    """Units in topological order: a feedthrough unit sees the outputs of the same instant.

    With ``y_j = g_j(x_j, u_j)`` the outputs of unit ``j`` and the units numbered in
    topological order, at ``t_{n+1}``: ``u_i(t_{n+1}) = y_j(t_{n+1})`` for every
    connection ``j -> i`` into a feedthrough input, each ``y_j`` read after ``u_j`` is set.
    """

    name = "gauss-seidel"

    def sequence(self, plan):
        return _propagation(plan)


class Jacobi(Algorithm):
    """Every output read first, then every input set (libcosim, ecos): one step of delay through feedthrough.

    At ``t_{n+1}``: ``u_i(t_{n+1}) = g_j(x_j(t_{n+1}), u_j(t_n))`` for every connection
    ``j -> i``: a feedthrough unit's outputs are read with its previous inputs.

    The controller's outputs read are ``tau(x_n, r_n, z_{n+1})`` (its integral has
    advanced, its inputs not yet), and its next ``doStep`` needs ``tau(x_{n+1}, r_{n+1},
    z_{n+1})``, whose saturation decides the integral's anti-windup. Where ``doStep`` left
    the controller's state as it was (no integral action, or anti-windup holding it), the
    read is the last ``doStep``'s output, the same inputs and state: one evaluation per
    step, as Gauss-Seidel (whose ``doStep`` reuses the output read at the same inputs and
    state); where the integral moved, the read evaluates the law again, at an argument
    that differs from the ``doStep``'s.
    """

    name = "jacobi"

    def sequence(self, plan):
        return (list(plan.reads.values()) + list(plan.feedthrough_writes.values())
                + list(plan.delayed_writes.values()))


ALGORITHMS = {cls.name: cls for cls in (GaussSeidel, Jacobi)}
EXECUTORS = ("auto", "native", "python")


# ---------------------------------------------------------------------------- execution
class CoSimulation:
    """Runs a :class:`System` with a fixed communication step.

    Nothing is loaded here beyond the model descriptions; a system that
    :meth:`System.check` finds wrong raises :class:`ConfigurationError` with
    every problem.

    Parameters
    ----------
    system : System
    h : float
        Communication step, s.
    algorithm : str or Algorithm
        A name in :data:`ALGORITHMS` or an instance.
    record : list of "unit.variable"
        Real variables recorded at every communication point (after the
        exchange); for an input, the value set. Default: every Real output.
    executor : {"auto", "native", "python"}
        Who executes the steps: the compiled loop (:mod:`cosim.native_exchange`:
        the same calls, blocks of up to :attr:`BLOCK` steps or about
        :attr:`BLOCK_SECONDS` per call from Python, observers given each block's
        rows with ``observe_rows``), or the Python loop (one step at a time).
        ``"auto"`` takes the compiled loop where it is available and the
        algorithm's step is the standard one; ``"native"`` requires it. The
        results are the same to the bit. After a run, :attr:`executed_by` says
        which one ran.
    events : list of Event
        Values set during the run (:class:`Event`); checked here.
    """

    BLOCK = 256                 # at most this many steps per call of the compiled loop
    BLOCK_SECONDS = 0.01        # and about this long (a stop request waits about this long)

    def __init__(self, system: System, h: float, algorithm="gauss-seidel", record=None,
                 executor: str = "auto", events=()) -> None:
        if isinstance(algorithm, str) and algorithm not in ALGORITHMS:
            raise ConfigurationError([f"algorithm must be one of {tuple(ALGORITHMS)}, got {algorithm!r}"])
        if executor not in EXECUTORS:
            raise ConfigurationError([f"executor must be one of {EXECUTORS}, got {executor!r}"])
        if not (isinstance(h, (int, float)) and h > 0 and math.isfinite(h)):
            raise ConfigurationError([f"communication step h must be > 0 and finite, got {h!r}"])
        self.system, self.h = system, float(h)
        self.algorithm = ALGORITHMS[algorithm]() if isinstance(algorithm, str) else algorithm
        if executor == "native":
            why = unavailable() or ("" if self.algorithm.standard_step else
                                    f"algorithm {self.algorithm.name!r} overrides Algorithm.step")
            if why:
                raise ConfigurationError([f"executor 'native' cannot run here: {why}"])
        self.executor, self.executed_by = executor, None
        self.mds, problems = read_descriptions(system.units)
        problems += system.check(self.mds)
        if problems:
            raise ConfigurationError(problems)
        self.events = sorted(events, key=lambda e: e.time)
        problems = event_problems(self.events, system, self.mds)
        if problems:
            raise ConfigurationError(problems)
        for message in system.unit_warnings(self.mds):
            warnings.warn(message, UnitWarning, stacklevel=2)
        self.order = system.order(self.mds)
        self.feedthrough = system.feedthrough(self.mds)
        self.record = list(record) if record is not None else self._default_record()
        problems = []
        for r in self.record:
            unit, _, var = r.partition(".")
            v = {x.name: x for x in self.mds[unit].modelVariables}.get(var) if unit in self.mds else None
            if v is None:
                problems.append(f"recorded variable {r!r} does not exist")
            elif v.type != "Real":
                problems.append(f"recorded variable {r!r} is a {v.type}, only Real variables are recorded")
        if problems:
            raise ConfigurationError(problems)

    def _default_record(self):
        return [f"{u.name}.{v.name}" for u in self.system.units for v in self.mds[u.name].modelVariables
                if v.causality == "output" and v.type == "Real"]

    def n_steps(self, t_end: float, t0: float = 0.0) -> int:
        """``N`` with ``t_end = t0 + N h``; :class:`ConfigurationError` unless whole, >= 1 and <= MAX_STEPS."""
        ratio = (t_end - t0) / self.h
        if not (1 - 1e-9 <= ratio <= MAX_STEPS):
            raise ConfigurationError([f"(t_end - t0) / h = {ratio:.6g} steps: must be between 1 and {MAX_STEPS:.0e}"])
        n = int(round(ratio))
        if abs(t0 + n * self.h - t_end) > 1e-9 * max(1.0, abs(t_end)):
            raise ConfigurationError([f"t_end - t0 = {t_end - t0!r} is not a whole number of steps h = {self.h!r}"])
        return n

    # ------------------------------------------------------------------ run
    def run(self, t_end: float, t0: float = 0.0, observers: Sequence[Observer] | None = None,
            stop: StopRequest | None = None):
        """Simulate from ``t0`` to ``t_end`` (a whole number of steps ``h``).

        Parameters
        ----------
        observers : list of :class:`cosim.results.Observer`, optional
            Each sees the names (``time`` first), then every communication point,
            then ``finished()`` or ``failed(reason)`` (also on an interruption).
            Without observers the result is recorded in memory and returned.
        stop : StopRequest, optional
            Checked between steps: once its ``reason`` is set, the run raises
            :class:`RunInterrupted`.

        Returns
        -------
        numpy structured array or None
            Without ``observers``: one record per communication point ``t0, t0 + h, ..., t_end``
            (``N + 1`` of them), one float64 field per column, ``time`` first, then the recorded variables
            by name (``result["time"]``, ``result["plant.p[3]"]``); with ``observers`` they have it, and
            None is returned.
        """
        n_steps = self.n_steps(t_end, t0)
        at: dict[int, list[Event]] = {}
        for e in self.events:
            n = int(event_step(e.time, t0, self.h))
            if n < n_steps:                  # an event at or after t_end changes nothing
                at.setdefault(n, []).append(e)
        memory = MemoryRecorder() if observers is None else None
        observers = [memory] if memory is not None else list(observers)
        stop = StopRequest() if stop is None else stop
        names = ("time", *self.record)
        units: dict[str, FmuUnit] = {}
        try:
            with observing(observers, names, n_steps + 1) as record:
                self._start_up(units, t0, t_end)
                plan = make_plan(self.system, units, self.order, self.feedthrough, self.record)
                alg = self.algorithm
                alg.prepare(plan)
                alg.initialize()
                for name, unit in units.items():      # what a unit warned of before the first step
                    for status, _, message in unit.messages:
                        if status == "warning":
                            warnings.warn(f"unit {name!r} at start: {message}", StartWarning, stacklevel=2)
                recorded = plan.recorded
                for observe in record:
                    observe(t0, recorded())
                native = alg.native() if self.executor != "python" else None
                if native is None and self.executor == "native":
                    raise ConfigurationError(["executor 'native' cannot run this system: an operation of the "
                                              "exchange or a unit's FMI function cannot be called from C"])
                self.executed_by = "python" if native is None else "native"
                if native is not None:
                    self._run_native(native, plan, observers, stop, t0, n_steps, units, at)
                    return memory.result() if memory is not None else None
                h, t = self.h, t0
                for n in range(n_steps):
                    if stop.reason is not None:
                        raise RunInterrupted(stop.reason, t)
                    if n in at:
                        self._apply(units, at[n], t)
                    alg.step(t, h)
                    t = t0 + (n + 1) * h
                    values = recorded()
                    for observe in record:
                        observe(t, values)
        finally:
            self._cleanup(units)
        return memory.result() if memory is not None else None

    @staticmethod
    def _apply(units, events, t) -> None:
        """Set the events' values before the step from ``t`` (:class:`SimulationError` naming a refusal)."""
        failures = {}
        for e in events:
            unit = units[e.unit]
            logged = len(unit.errors())
            try:
                unit.set({e.variable: e.value})
            except FMICallException as exc:
                failures[e.unit] = f"event {e}: {describe(unit, exc, t)}"
                continue
            refused = unit.errors()[logged:]      # pythonfmu returns no error from a setter: it logs one
            if refused:
                failures[e.unit] = f"event {e}: {'; '.join(refused)}"
        if failures:
            raise SimulationError(f"an event failed at t = {t:.16g}", failures)

    def _run_native(self, native: NativeExchange, plan: ExchangePlan, observers, stop: StopRequest, t0: float,
                    n_steps: int, units=None, at=None) -> None:
        """Steps ``0 .. n_steps - 1`` in blocks on the compiled loop; after each block (also one interrupted by
        an exception as it returned) its complete rows go to the observers, then a failure is raised as the
        Python loop raises it, or a stop request. Blocks grow from one step to about :attr:`BLOCK_SECONDS` of
        work, at most :attr:`BLOCK` steps, so that a stop request waits little however slow the units are."""
        h, n, size = self.h, 0, 1
        at = at or {}
        pending = sorted(at)
        rows = np.empty((min(self.BLOCK, n_steps), native.width))
        while n < n_steps:
            if stop.reason is not None:
                raise RunInterrupted(stop.reason, t0 + n * h if n else t0)
            while pending and pending[0] <= n:
                self._apply(units, at[pending.pop(0)], t0 + n * h)
            count = min(size, n_steps - n, (pending[0] - n) if pending else n_steps)
            w0 = time.perf_counter()
            try:
                failed = native.run(t0, h, n, rows[:count])
            finally:
                done = native.done
                if done:
                    for obs in observers:
                        obs.observe_rows(rows[:done])
                n += done
            if failed == DO_STEP_FAILED:
                raise plan.step_error(t0 + n * h if n else t0, native.statuses[:len(plan.raw)])
            if failed != NO_FAILURE:
                op = self.algorithm.exchange[failed]
                raise plan.operation_error(op, FMICallException(op.function, native.statuses[0]))
            elapsed = max(time.perf_counter() - w0, 1e-9)
            size = max(1, min(self.BLOCK, 2 * count, int(count * self.BLOCK_SECONDS / elapsed)))

    def _start_up(self, units, t0, t_end):
        failures = {}
        for u in self.system.units:
            try:
                unit = FmuUnit(u.fmu, u.name, model_description=self.mds[u.name])
            except (FmuLoadError, FMICallException, OSError) as exc:
                failures[u.name] = f"cannot instantiate {u.fmu}: {exc}"
                continue
            units[u.name] = unit
            try:
                unit.initialize(t0, t_end, u.parameters)
            except FMICallException as exc:
                failures[u.name] = describe(unit, exc, t0)
            else:
                errs = unit.errors()
                if errs:   # our FMUs log invalid parameters at exitInitializationMode
                    failures[u.name] = f"initialisation logged: {'; '.join(errs)}"
        if failures:
            raise SimulationError("setup failed", failures)

    @staticmethod
    def _cleanup(units):
        for unit in units.values():
            unit.close()      # never raises; an abandoned unit is not called
