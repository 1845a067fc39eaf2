"""Scenarios as co-simulation systems: from the cores' parameters, or from an SSP file. The loop's connections and
the recorded columns are read from the units' model descriptions (:mod:`arm_app.wiring`).

May import: :mod:`cosim`, the modules of :mod:`arm_app` below it (``build``, ``mapping``, ``scenarios``,
``sources``, ``wiring``).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from cosim.fmu import FmuLoadError, read_description
from cosim.master import ConfigurationError, CoSimulation, Connection, Event, StopRequest, System, Unit, event_problems
from cosim.results import MemoryRecorder, ProgressBar
from .sources import add_source
from cosim.ssp import SspError, read_events, system_from_ssp, write_ssp

from .build import ensure_built
from .mapping import fmu_parameters
from .scenarios import Scenario
from .wiring import COLUMNS, columns, components, loop_connections

__all__ = ["scenario_system", "system_from_ssp", "simulate_fmus", "simulate_ssp", "export_ssp", "scenario_events",
           "RECORD"]

RECORD = COLUMNS[1:]   # the paper arm's: the same columns as the direct simulation


def scenario_system(sc: Scenario, fmus: dict | None = None, swap: dict | None = None) -> System:
    """The closed loop of ``sc``: plant, controller and trajectory units and their connections, read from the
    units' model descriptions (:func:`arm_app.wiring.loop_connections`; the paper arm's: 18). The units are the
    FMUs of the scenario's arm (:func:`arm_app.wiring.components`: the paper's, or a described arm's
    ``Planar2Plant``, ``Planar2Controller``, ``Planar2Trajectory``).

    ``swap`` maps an instance name to another FMU file of the same interface; such a unit gets the
    scenario's parameters that its FMU declares (another plant need not have every ArmPlant parameter).
    """
    stems = components(sc.arm)
    if sc.controller_kind != "task-space":
        stems["controller"] = "JointPidController"
    unknown = sorted(set(swap or {}) - set(stems))
    if unknown:
        raise ConfigurationError([f"--set {u}.fmu: no unit {u!r} (units: {', '.join(stems)})" for u in unknown])
    needed = [stem for inst, stem in stems.items() if inst not in (swap or {})]
    fmus = dict(ensure_built(names=needed) if fmus is None else fmus)
    missing = [stem for stem in needed if stem not in fmus]
    if missing:
        raise ConfigurationError([f"scenario {sc.name}: no FMU {stem} among the FMUs given ({', '.join(fmus)})"
                                  for stem in missing])
    pars = fmu_parameters(sc)
    paths = {inst: Path((swap or {}).get(inst) or fmus[stem]) for inst, stem in stems.items()}
    for inst in swap or {}:
        try:
            declared = {v.name for v in read_description(paths[inst]).modelVariables}
        except FmuLoadError as exc:
            raise ConfigurationError([f"unit {inst!r}: {exc}"]) from None
        pars[inst] = {k: v for k, v in pars[inst].items() if k in declared}
    units = tuple(Unit(inst, paths[inst], pars[inst]) for inst in stems)
    mds = System(units, ()).descriptions()
    conns = tuple(Connection(*c) for c in loop_connections({u.name: mds[u.name].modelVariables for u in units}))
    return System(units, conns)


def simulate_fmus(sc: Scenario, algorithm: str = "gauss-seidel", system: System | None = None,
                  progress: bool = False, observers=None, stop: StopRequest | None = None, events=None):
    """Run ``sc`` (or ``system`` with ``sc``'s h and t_end) through the FMPy master.

    ``events`` (:class:`cosim.master.Event`) default to the scenario's own (``sc.events``). The recorded columns
    are :func:`arm_app.wiring.columns` of the system's units (their model descriptions).
    Returns the result as a structured array, recorded in memory, unless
    ``observers`` (e.g. a :class:`cosim.results.ResultWriter`) take it; then None.
    """
    system = scenario_system(sc) if system is None else system
    memory = MemoryRecorder() if observers is None else None
    chosen = [memory] if memory is not None else list(observers)
    if progress:
        chosen.append(ProgressBar())
    events = list(scenario_events(sc) if events is None else events)
    mds = system.descriptions()
    record = columns({inst: md.modelVariables for inst, md in mds.items()})[1:]
    CoSimulation(system, sc.h, algorithm, record=record, events=events).run(sc.t_end, observers=chosen, stop=stop)
    return memory.result() if memory is not None else None


def scenario_events(sc: Scenario) -> list:
    """The scenario's timed events as :class:`cosim.master.Event` (empty for most scenarios)."""
    return [Event(t, inst, var, value) for t, inst, var, value in getattr(sc, "events", ())]


def export_ssp(sc: Scenario, path, fmus: dict | None = None, swap: dict | None = None, events=None) -> Path:
    """Write the scenario's closed loop as an SSP file (the FMUs inside; ``swap`` as :func:`scenario_system`)
    with its timed events (``events`` added to the scenario's own): those on inputs as a signal source unit
    connected to them (:func:`arm_app.sources.add_source`), those on parameters in the file's annotation."""
    system = scenario_system(sc, fmus, swap)
    events = scenario_events(sc) + list(events or [])
    mds = system.descriptions()
    problems = event_problems(events, system, mds)
    if problems:
        raise ConfigurationError(problems)
    with tempfile.TemporaryDirectory(prefix="source_") as d:
        system, events = add_source(system, events, mds, 0.0, sc.h, int(round(sc.t_end / sc.h)), Path(d))
        loop = components(sc.arm)
        pars = {**fmu_parameters(sc), **{u.name: u.parameters for u in system.units if u.name not in loop}}
        return write_ssp(path, sc.name, {u.name: u.fmu for u in system.units}, pars, 0.0, sc.t_end,
                         connections=[(c.start_unit, c.start_var, c.end_unit, c.end_var) for c in system.connections],
                         step=sc.h, events=[(e.time, e.unit, e.variable, e.value) for e in events])


def simulate_ssp(path, sc: Scenario, algorithm: str = "gauss-seidel", overrides: dict | None = None,
                 progress: bool = False, swap: dict | None = None, observers=None, stop: StopRequest | None = None,
                 events=None):
    """Run an SSP file with ``sc``'s step and end time, and the timed events of the file's annotation
    followed by ``events``.

    ``overrides`` sets raw FMU variables (``{"plant.m_load": 10.0}``) over the
    file's values; ``swap`` replaces a component's FMU (``{"plant": "Other.fmu"}``).
    The extracted archive is removed on every path, failures included.
    """
    with tempfile.TemporaryDirectory(prefix="ssp_") as d:
        system = system_from_ssp(path, d)
        names = [u.name for u in system.units]
        for key, value in (overrides or {}).items():
            inst, _, var = key.partition(".")
            if inst not in names or not var:
                raise SspError(f"--set {key}: no component {inst!r} in SSP file {path} (components: {names})")
            u = system.unit(inst)
            system = system.replace_unit(inst, parameters={**u.parameters, var: value})
        for inst, fmu in (swap or {}).items():
            if inst not in names:
                raise SspError(f"--set {inst}.fmu: no component {inst!r} in SSP file {path} (components: {names})")
            system = system.replace_unit(inst, fmu=Path(fmu))
        from_file = [Event(*e) for e in read_events(path)]
        return simulate_fmus(sc, algorithm, system, progress, observers, stop, from_file + list(events or []))
