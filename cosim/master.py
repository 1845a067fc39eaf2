"""A fixed-step co-simulation master over FMPy (``fmpy.fmi2.FMU2Slave``).

Structure and execution are kept apart. A :class:`System` (units, their FMU
files and parameter values, and connections) is checked once, before any FMU is
instantiated; :class:`CoSimulation` runs it.

Call order of :meth:`CoSimulation.run`
--------------------------------------
1. *setup*: instantiate every unit, ``fmi2SetupExperiment``, enter
   initialisation mode, set parameters and start values, exit initialisation mode;
2. *initialise*: propagate the initial outputs through the direct-feedthrough
   graph (units in topological order; each unit's inputs are set before its
   outputs are read), record ``t0``;
3. *step* ``n = 0 .. N-1``: ``fmi2DoStep(t_n, h)`` on every unit, with
   ``t_n = t0 + n h`` (an integer step count, never ``t += h``), then exchange
   the values at ``t_{n+1}`` and record:

   * ``gauss-seidel``: as in 2, in the topological order of the declared
     ``ModelStructure`` dependencies, so a unit with direct feedthrough (the
     controller) sees the outputs of ``t_{n+1}`` before its outputs are read:
     zero-delay sampled control;
   * ``jacobi``: every output is read first, then every input is set, as in
     libcosim and ecos: a feedthrough unit's outputs are those of its previous
     inputs (one step of delay around the loop).

4. *cleanup* (always, in ``finally``): ``fmi2Terminate`` and ``fmi2FreeInstance``.

Errors of one call are collected over all units and raised once, naming each
unit, the FMI function, the status and the messages the unit logged.
"""
from __future__ import annotations

import math
import os
import sys
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from .fmu import FMICallException, FmuUnit, STATUS

__all__ = ["Unit", "Connection", "System", "CoSimulation", "ConfigurationError", "AlgebraicLoopError",
           "SimulationError", "ALGORITHMS", "STATUS"]

ALGORITHMS = ("gauss-seidel", "jacobi")


class ConfigurationError(ValueError):
    """The system is not well formed; ``problems`` lists every problem found."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("invalid system:\n  " + "\n  ".join(self.problems))


class AlgebraicLoopError(ConfigurationError):
    """Direct-feedthrough connections form a loop; ``loop`` lists it."""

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


@dataclass(frozen=True)
class Connection:
    """``start_unit.start_var -> end_unit.end_var``."""

    start_unit: str
    start_var: str
    end_unit: str
    end_var: str

    def __str__(self) -> str:
        return f"{self.start_unit}.{self.start_var} -> {self.end_unit}.{self.end_var}"


@dataclass(frozen=True)
class System:
    """Units and connections (structure only). Check with :meth:`check`."""

    units: tuple
    connections: tuple

    def unit(self, name: str) -> Unit:
        for u in self.units:
            if u.name == name:
                return u
        raise KeyError(name)

    def replace_unit(self, name: str, **changes) -> "System":
        """A copy with unit ``name`` changed (e.g. ``fmu=`` another FMU of the same interface)."""
        self.unit(name)
        return replace(self, units=tuple(replace(u, **changes) if u.name == name else u for u in self.units))

    def descriptions(self) -> dict:
        return {u.name: read_model_description(str(u.fmu)) for u in self.units}

    # ------------------------------------------------------------------ checks
    def check(self, mds: dict | None = None) -> list[str]:
        """Raise :class:`ConfigurationError` listing every problem; else return :meth:`order`."""
        problems = []
        names = [u.name for u in self.units]
        for n in sorted({n for n in names if names.count(n) > 1}):
            problems.append(f"unit name {n!r} is used more than once")
        if mds is None:
            mds = {}
            for u in self.units:
                try:
                    mds[u.name] = read_model_description(str(u.fmu))
                except Exception as exc:  # noqa: BLE001 - reported with the unit's name
                    problems.append(f"unit {u.name!r}: cannot read {u.fmu}: {exc}")
        variables = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
        for u in self.units:
            if u.name not in variables:
                continue
            for p in u.parameters:
                v = variables[u.name].get(p)
                if v is None:
                    problems.append(f"unit {u.name!r}: no variable {p!r} in {Path(u.fmu).name}")
                elif v.causality not in ("parameter", "input") or v.variability == "constant":
                    problems.append(f"unit {u.name!r}: {p!r} is a {v.variability} {v.causality}, it cannot be set")
        driven = {}
        for c in self.connections:
            bad = False
            for unit, var, want in ((c.start_unit, c.start_var, "output"), (c.end_unit, c.end_var, "input")):
                if unit not in variables:
                    if unit not in names:
                        problems.append(f"connection {c}: unknown unit {unit!r}")
                    bad = True
                    continue
                v = variables[unit].get(var)
                if v is None:
                    problems.append(f"connection {c}: no variable {var!r} in unit {unit!r}")
                    bad = True
                elif v.causality != want:
                    problems.append(f"connection {c}: {unit}.{var} is a {v.causality}, expected an {want}")
                    bad = True
            if bad:
                continue
            s, e = variables[c.start_unit][c.start_var], variables[c.end_unit][c.end_var]
            if s.type != e.type:
                problems.append(f"connection {c}: type {s.type} does not match {e.type}")
            if (s.unit or e.unit) and s.unit != e.unit:
                problems.append(f"connection {c}: unit {s.unit or 'none'} does not match {e.unit or 'none'}")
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
        if problems:
            raise ConfigurationError(problems)
        return self.order(mds)  # raises AlgebraicLoopError

    def feedthrough(self, mds) -> set:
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
        """Units in topological order of the direct-feedthrough connections."""
        ft = self.feedthrough(mds)
        edges = {u.name: set() for u in self.units}
        why = {}
        for c in self.connections:
            if (c.end_unit, c.end_var) in ft and c.start_unit != c.end_unit:
                edges[c.start_unit].add(c.end_unit)
                why.setdefault((c.start_unit, c.end_unit), c)
            elif (c.end_unit, c.end_var) in ft:
                raise AlgebraicLoopError([f"{c.start_unit}.{c.start_var}", f"{c.end_unit}.{c.end_var}"])
        order, state = [], {}

        def visit(n, path):
            if state.get(n) == 1:
                cyc = path[path.index(n):]          # ends with n again
                raise AlgebraicLoopError([str(why[(a, b)]) for a, b in zip(cyc, cyc[1:])])
            if state.get(n) == 2:
                return
            state[n] = 1
            for m in sorted(edges[n]):
                visit(m, path + [m])
            state[n] = 2
            order.append(n)

        for u in self.units:
            visit(u.name, [u.name])
        return order[::-1]


def _progress(enabled: bool):
    """A minimal progress bar on stderr: only on a terminal, not under CI, after 1 s."""
    if not enabled or not sys.stderr.isatty() or os.environ.get("CI"):
        return lambda frac: None, lambda: None
    t0 = _time.perf_counter()
    last = [0.0]

    def update(frac):
        now = _time.perf_counter()
        if now - t0 < 1.0 or now - last[0] < 0.1:
            return
        last[0] = now
        n = int(frac * 30)
        sys.stderr.write(f"\r[{'#' * n}{'.' * (30 - n)}] {frac * 100:5.1f}%")
        sys.stderr.flush()

    def done():
        if _time.perf_counter() - t0 >= 1.0:
            sys.stderr.write("\r" + " " * 40 + "\r")
            sys.stderr.flush()

    return update, done


class CoSimulation:
    """Runs a :class:`System` with a fixed communication step.

    Parameters
    ----------
    system : System
    h : float
        Communication step, s.
    algorithm : {"gauss-seidel", "jacobi"}
    record : list of "unit.variable"
        Real variables recorded at every communication point (after the
        exchange); for an input, the value set.
    """

    def __init__(self, system: System, h: float, algorithm: str = "gauss-seidel", record=None,
                 progress: bool = True) -> None:
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"communication step h must be > 0 and finite, got {h!r}")
        self.system, self.h, self.algorithm = system, float(h), algorithm
        self.mds = system.descriptions()
        self.order = system.check(self.mds)
        self.feedthrough = system.feedthrough(self.mds)
        self.record = list(record) if record is not None else self._default_record()
        problems = []
        for r in self.record:
            unit, _, var = r.partition(".")
            md = self.mds.get(unit)
            if md is None or var not in {v.name for v in md.modelVariables}:
                problems.append(f"recorded variable {r!r} does not exist")
        if problems:
            raise ConfigurationError(problems)
        self.progress = progress

    def _default_record(self):
        out = []
        for u in self.system.units:
            out += [f"{u.name}.{v.name}" for v in self.mds[u.name].modelVariables
                    if v.causality == "output" and v.type == "Real"]
        return out

    # ------------------------------------------------------------------ run
    def run(self, t_end: float, t0: float = 0.0) -> np.ndarray:
        """Simulate from ``t0`` to ``t_end`` (a whole number of steps); structured array, ``time`` first."""
        n_steps = int(round((t_end - t0) / self.h))
        if n_steps < 1 or abs(t0 + n_steps * self.h - t_end) > 1e-9 * max(1.0, abs(t_end)):
            raise ValueError(f"t_end - t0 = {t_end - t0!r} is not a positive whole number of steps h = {self.h!r}")
        units: dict[str, FmuUnit] = {}
        try:
            self._setup(units, t0, t_end)
            plan = self._plan(units)
            data = np.empty((n_steps + 1, 1 + len(self.record)))
            self._exchange(units, plan, gauss_seidel=True)          # initialisation
            data[0, 0] = t0
            data[0, 1:] = self._recorded(plan)
            update, done = _progress(self.progress)
            h = self.h
            for n in range(n_steps):
                t = t0 + n * h
                self._step_all(units, t, h)
                self._exchange(units, plan, gauss_seidel=self.algorithm == "gauss-seidel")
                data[n + 1, 0] = t0 + (n + 1) * h
                data[n + 1, 1:] = self._recorded(plan)
                update((n + 1) / n_steps)
            done()
        finally:
            self._cleanup(units)
        out = np.empty(n_steps + 1, dtype=[("time", np.float64)] + [(r, np.float64) for r in self.record])
        out.view(np.float64).reshape(data.shape)[:] = data
        return out

    def _setup(self, units, t0, t_end):
        failures = {}
        for u in self.system.units:
            try:
                unit = FmuUnit(u.fmu, u.name, model_description=self.mds[u.name])
            except Exception as exc:  # noqa: BLE001
                failures[u.name] = f"cannot instantiate {u.fmu}: {exc}"
                continue
            units[u.name] = unit
            try:
                unit.fmu.setupExperiment(startTime=t0, stopTime=t_end)
                unit.fmu.enterInitializationMode()
                if u.parameters:
                    unit.set(u.parameters)
                unit.fmu.exitInitializationMode()
                unit.time = t0
            except FMICallException as exc:
                failures[u.name] = self._describe(unit, exc, t0)
            else:
                errs = unit.errors()
                if errs:   # our FMUs log invalid parameters at exitInitializationMode
                    failures[u.name] = f"initialisation logged: {'; '.join(errs)}"
        if failures:
            raise SimulationError("setup failed", failures)

    def _plan(self, units):
        """Value references for the exchange and the recording (computed once)."""
        out_vrs = {n: [] for n in units}     # per unit: output names to read
        for c in self.system.connections:
            if c.start_var not in out_vrs[c.start_unit]:
                out_vrs[c.start_unit].append(c.start_var)
        for r in self.record:
            unit, _, var = r.partition(".")
            causality = units[unit].variable(var).causality
            if causality == "output" and var not in out_vrs[unit]:
                out_vrs[unit].append(var)
        values = {n: dict.fromkeys(vs, 0.0) for n, vs in out_vrs.items()}
        ft_in, late_in = {n: [] for n in units}, {n: [] for n in units}
        for c in self.system.connections:
            target = ft_in if (c.end_unit, c.end_var) in self.feedthrough else late_in
            target[c.end_unit].append((units[c.end_unit].variable(c.end_var).valueReference, c.start_unit, c.start_var))
        rec = [tuple(r.partition(".")[::2]) for r in self.record]
        # a recorded input shows the value set in the exchange (its start value before that)
        rec_inputs = {(u, v): units[u].variable(v).valueReference for u, v in rec if v not in out_vrs[u]}
        readers = {n: units[n].real_reader(units[n].vr(vs)) for n, vs in out_vrs.items() if vs}
        writers = {(key, n): units[n].real_writer([vr for vr, _, _ in items])
                   for key, table in (("ft_in", ft_in), ("late_in", late_in)) for n, items in table.items() if items}
        return dict(out_names=out_vrs, readers=readers, writers=writers, track_inputs=bool(rec_inputs),
                    values=values, ft_in=ft_in, late_in=late_in, rec=rec, rec_inputs=rec_inputs, inputs_set={},
                    initial={(u.name, k): v for u in self.system.units for k, v in u.parameters.items()})

    def _read(self, units, plan, name):
        reader = plan["readers"].get(name)
        if reader is not None:
            try:
                vals = reader()
            except FMICallException as exc:
                raise SimulationError("reading outputs failed", {name: self._describe(units[name], exc)}) from None
            plan["values"][name] = dict(zip(plan["out_names"][name], vals))

    def _write(self, units, plan, name, key):
        items = plan[key][name]
        if not items:
            return
        values = plan["values"]
        vals = [values[su][sv] for _, su, sv in items]
        try:
            plan["writers"][key, name](vals)
        except FMICallException as exc:
            raise SimulationError("setting inputs failed", {name: self._describe(units[name], exc)}) from None
        if plan["track_inputs"]:
            inputs_set = plan["inputs_set"]
            for (vr, _, _), v in zip(items, vals):
                inputs_set[(name, vr)] = v

    def _exchange(self, units, plan, gauss_seidel: bool):
        if gauss_seidel:
            for name in self.order:
                self._write(units, plan, name, "ft_in")
                self._read(units, plan, name)
        else:
            for name in self.order:
                self._read(units, plan, name)
            for name in self.order:
                self._write(units, plan, name, "ft_in")
        for name in self.order:
            self._write(units, plan, name, "late_in")

    def _recorded(self, plan):
        values = plan["values"]
        if not plan["track_inputs"]:
            return [values[unit][var] for unit, var in plan["rec"]]
        out = []
        for unit, var in plan["rec"]:
            vals = values[unit]
            if var in vals:
                out.append(vals[var])
            else:
                vr = plan["rec_inputs"][unit, var]
                out.append(plan["inputs_set"].get((unit, vr), plan["initial"].get((unit, var), math.nan)))
        return out

    def _step_all(self, units, t, h):
        failures = {}
        for name in self.order:
            try:
                units[name].fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            except FMICallException as exc:
                failures[name] = self._describe(units[name], exc, t)
        if failures:
            raise SimulationError(f"doStep at t = {t:.16g} failed", failures)

    @staticmethod
    def _describe(unit: FmuUnit, exc: FMICallException, t=None) -> str:
        msgs = unit.errors()
        at = f" at t = {t:.16g}" if t is not None else ""
        return f"{str(exc).rstrip('.')}{at}" + (f": {'; '.join(msgs[-3:])}" if msgs else "")

    def _cleanup(self, units):
        for unit in units.values():
            try:
                unit.close()
            except Exception:  # noqa: BLE001 - cleanup goes on for the other units
                pass

