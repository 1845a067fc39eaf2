"""Scenarios as co-simulation systems: from the cores' parameters, or from an SSP file."""
from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

from .build import ensure_built
from .direct import COLUMNS
from .mapping import fmu_parameters
from .master import CoSimulation, Connection, System, Unit
from .scenarios import Scenario
from .ssp import COMPONENTS, loop_connections, write_ssp

__all__ = ["scenario_system", "system_from_ssp", "simulate_fmus", "simulate_ssp", "export_ssp", "RECORD"]

RECORD = COLUMNS[1:]   # the same columns as the direct simulation


def scenario_system(sc: Scenario, fmus: dict | None = None, swap: dict | None = None) -> System:
    """The closed loop of ``sc``: plant, controller and trajectory units and their 24 connections.

    ``swap`` maps an instance name to another FMU file of the same interface.
    """
    fmus = dict(ensure_built() if fmus is None else fmus)
    pars = fmu_parameters(sc)
    stems = dict(COMPONENTS)
    if sc.controller_kind != "task-space":
        stems["controller"] = "JointPidController"
    paths = {inst: Path((swap or {}).get(inst, fmus[stem])) for inst, stem in stems.items()}
    units = tuple(Unit(inst, paths[inst], pars[inst]) for inst in COMPONENTS)
    conns = tuple(Connection(*c) for c in loop_connections())
    return System(units, conns)


def _parse(kind: str, text: str):
    if kind == "Real":
        return float(text.replace("INF", "inf"))
    if kind in ("Integer", "Enumeration"):
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


def system_from_ssp(path, unzip_dir) -> System:
    """Read an SSP 1.0 archive with ``fmpy.ssp.ssd.read_ssd`` (schema-validated) into a :class:`System`.

    The archive is unpacked into ``unzip_dir``, which must outlive the simulation.
    """
    from fmpy.ssp.ssd import read_ssd

    with zipfile.ZipFile(path) as z:
        z.extractall(unzip_dir)
    ssd = read_ssd(str(path))
    units = []
    for comp in ssd.system.elements:
        pars = {}
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues or []:
                for p in pset.parameters:
                    pars[p.name] = _parse(p.type, p.value)
        units.append(Unit(comp.name, Path(unzip_dir) / comp.source, pars))
    conns = tuple(Connection(c.startElement, c.startConnector, c.endElement, c.endConnector)
                  for c in ssd.system.connections)
    return System(tuple(units), conns)


def simulate_fmus(sc: Scenario, algorithm: str = "gauss-seidel", system: System | None = None,
                  progress: bool = False):
    """Run ``sc`` (or ``system`` with ``sc``'s h and t_end) through the FMPy master."""
    system = scenario_system(sc) if system is None else system
    return CoSimulation(system, sc.h, algorithm, record=RECORD, progress=progress).run(sc.t_end)


def export_ssp(sc: Scenario, path, fmus: dict | None = None) -> Path:
    """Write the scenario's closed loop as an SSP file (the FMUs inside)."""
    system = scenario_system(sc, fmus)
    return write_ssp(path, sc.name, {u.name: u.fmu for u in system.units}, fmu_parameters(sc), 0.0, sc.t_end)


def simulate_ssp(path, sc: Scenario, algorithm: str = "gauss-seidel", overrides: dict | None = None,
                 progress: bool = False):
    """Run an SSP file with ``sc``'s step and end time; ``overrides`` sets raw FMU variables."""
    with tempfile.TemporaryDirectory(prefix="ssp_") as d:
        system = system_from_ssp(path, d)
        for key, value in (overrides or {}).items():
            inst, _, var = key.partition(".")
            u = system.unit(inst)
            system = system.replace_unit(inst, parameters={**u.parameters, var: value})
        return simulate_fmus(sc, algorithm, system, progress)

