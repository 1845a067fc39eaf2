"""The arm's closed loop as names, sized by the units' declared variables: its components, their connections, the
result columns and the tip deviation; for the paper's arm and for an arm described as data (``arm``: the name of
``fmu_plant/arms/<arm>.toml``).

May import: :mod:`cosim.master` (its error), the units' declarations (:mod:`fmu_plant.plant_unit`,
:mod:`fmu_controller.controller_unit`, :mod:`fmu_trajectory.trajectory_unit`), :mod:`arm_app.build_c` (the
described arms' FMU names).
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

from cosim.master import ConfigurationError

__all__ = ["COMPONENTS", "components", "RECORDED", "declared_variables", "vectors", "loop_connections", "columns",
           "COLUMNS", "vector_columns", "deviation", "WiringError"]

# instance name -> FMU file stem
COMPONENTS = {"plant": "ArmPlant", "controller": "TaskSpaceController", "trajectory": "TaskTrajectory"}
# the recorded vectors, by unit, in the order of the result's columns (after "time"); their sizes are declared
RECORDED = (("plant", ("q", "qd", "p")), ("trajectory", ("p_ref", "v_ref", "a_ref")), ("controller", ("tau",)))

_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")


class WiringError(ConfigurationError):
    """Units whose declared variables cannot be wired: an input two units provide, vectors of different sizes,
    a recorded unit or vector that is not there (``problems`` lists each)."""


def components(arm: str | None = None) -> dict[str, str]:
    """Instance name -> FMU file stem of the loop of the paper's arm (:data:`COMPONENTS`, ``arm`` None) or of the
    described arm ``arm``: its plant, task-space controller and trajectory FMUs (``Planar2Plant``, ...), read from
    the builds' tables (:data:`arm_app.build_c.ARM_FMUS` and its controller and trajectory tables).

    Raises
    ------
    WiringError
        ``arm`` has no FMUs (no description ``fmu_plant/arms/<arm>.toml``).
    """
    if arm is None:
        return dict(COMPONENTS)
    from .build_c import ARM_CONTROLLER_FMUS, ARM_FMUS, ARM_TRAJECTORY_FMUS

    tables = {"plant": ARM_FMUS, "controller": ARM_CONTROLLER_FMUS, "trajectory": ARM_TRAJECTORY_FMUS}
    out = {inst: [stem for stem, a in table.items() if a == arm] for inst, table in tables.items()}
    missing = [inst for inst, stems in out.items() if len(stems) != 1]
    if missing:
        raise WiringError([f"arm {arm!r} has no {inst} FMU (the described arms: {sorted(set(ARM_FMUS.values()))})"
                           for inst in missing])
    return {inst: stems[0] for inst, stems in out.items()}


def declared_variables(arm: str | None = None) -> dict[str, list]:
    """The variables the units declare (name and causality), by instance of :func:`components`: what their FMUs'
    model descriptions list; of the paper's arm (``arm`` None) or of the described arm ``arm`` (its plant,
    task-space controller and trajectory along its task axes)."""
    if arm is not None:
        from fmu_controller.controller_unit import described_controller_unit
        from fmu_plant.plant_unit import described_unit
        from fmu_trajectory.trajectory_unit import trajectory_declaration

        plant = described_unit(arm)
        return {"plant": list(plant.variables), "controller": list(described_controller_unit(arm).variables),
                "trajectory": list(trajectory_declaration(plant.task).variables)}
    from fmu_controller.controller_unit import TASK_SPACE_VARIABLES
    from fmu_plant.plant_unit import ARM_PLANT
    from fmu_trajectory.trajectory_unit import TRAJECTORY_VARIABLES

    return {"plant": list(ARM_PLANT.variables), "controller": list(TASK_SPACE_VARIABLES),
            "trajectory": list(TRAJECTORY_VARIABLES)}


def vectors(variables: Sequence, causality: str) -> dict[str, list[str]]:
    """The variables of ``causality`` grouped by vector in declaration order: ``{"q": ["q[1]", "q[2]"],
    "grip": ["grip"]}`` (a scalar is a vector of its own name; elements sorted by index).

    ``variables``: objects with ``name`` and ``causality`` (a slave's ``VARIABLES``, a model description's
    ``modelVariables``)."""
    out: dict[str, list[tuple[int, str]]] = {}
    for v in variables:
        if v.causality != causality:
            continue
        m = _ELEMENT.match(v.name)
        base, index = (m.group(1), int(m.group(2))) if m else (v.name, 0)
        out.setdefault(base, []).append((index, v.name))
    return {base: [n for _, n in sorted(elements)] for base, elements in out.items()}


def loop_connections(variables: Mapping[str, Sequence] | None = None) -> list[tuple[str, str, str, str]]:
    """``(start element, start connector, end element, end connector)`` of the closed loop of the units
    ``variables`` (instance -> declared variables; default :func:`declared_variables`).

    Each input vector of a unit is connected to the output vector of the same name of the one other unit that
    declares it, element by element. The vectors are taken by providing unit (in the order of ``variables``), then
    its outputs in declaration order; the connections run over the element index first (every vector's ``[1]``,
    then every ``[2]``, ...). An input no unit provides stays open (the plant's ``grip``: events set it).

    Raises
    ------
    WiringError
        An input two units provide, or an output and its input of different sizes.
    """
    variables = declared_variables() if variables is None else variables
    outputs = {inst: vectors(vs, "output") for inst, vs in variables.items()}
    inputs = {inst: vectors(vs, "input") for inst, vs in variables.items()}
    problems = []
    for end, ins in inputs.items():
        for name in ins:
            providers = [s for s in outputs if s != end and name in outputs[s]]
            if len(providers) > 1:
                problems.append(f"{end}.{name}: an output of {' and '.join(providers)}")
    signals = []
    for start, outs in outputs.items():
        for name, elements in outs.items():
            for end, ins in inputs.items():
                if end != start and name in ins:
                    if len(ins[name]) != len(elements):
                        problems.append(f"{start}.{name} ({len(elements)} elements) -> {end}.{name} "
                                        f"({len(ins[name])} elements)")
                    signals.append((start, elements, end, ins[name]))
    if problems:
        raise WiringError([f"cannot wire the loop: {p}" for p in problems])
    size = max((len(s[1]) for s in signals), default=0)
    return [(start, outs[i], end, ins[i]) for i in range(size) for start, outs, end, ins in signals if i < len(outs)]


def columns(variables: Mapping[str, Sequence] | None = None) -> tuple[str, ...]:
    """The result's columns: ``time``, then the :data:`RECORDED` vectors of the units ``variables`` (instance ->
    declared variables; default :func:`declared_variables`), every element as ``instance.name[i]``.

    Raises
    ------
    WiringError
        A recorded vector its unit does not declare (as an output).
    """
    variables = declared_variables() if variables is None else variables
    out, problems = ["time"], []
    for inst, names in RECORDED:
        if inst not in variables:
            problems.append(f"no unit {inst!r} to record {', '.join(names)} of (units: {', '.join(variables)})")
            continue
        outs = vectors(variables[inst], "output")
        problems += [f"{inst} declares no output {n} (recorded: {', '.join(names)})" for n in names if n not in outs]
        out += [f"{inst}.{e}" for n in names if n in outs for e in outs[n]]
    if problems:
        raise WiringError(problems)
    return tuple(out)


COLUMNS = columns()


def vector_columns(result, name: str) -> list[str]:
    """The columns ``name[1]``, ``name[2]``, ... of ``result`` (a structured array or a mapping of columns), in
    index order: as many as the result records."""
    names = result.dtype.names if hasattr(result, "dtype") else tuple(result)
    found = sorted((int(m.group(1)), c) for c in names for m in [re.fullmatch(re.escape(name) + r"\[(\d+)\]", c)]
                   if m)
    return [c for _, c in found]


def deviation(result) -> np.ndarray:
    """Tip deviation ``p - p_ref`` (N x m, m the task coordinates the result's columns hold) of a result with the
    columns ``plant.p[i]`` and ``trajectory.p_ref[i]`` (:func:`columns`), m.

    Raises
    ------
    WiringError
        The result's ``plant.p`` and ``trajectory.p_ref`` have different elements, or none.
    """
    p, p_ref = vector_columns(result, "plant.p"), vector_columns(result, "trajectory.p_ref")
    if not p or [c.partition("[")[2] for c in p] != [c.partition("[")[2] for c in p_ref]:
        raise WiringError([f"a deviation needs plant.p[i] and trajectory.p_ref[i] of the same i; the result has "
                           f"{', '.join(p) or 'no plant.p'} and {', '.join(p_ref) or 'no trajectory.p_ref'}"])
    return np.column_stack([result[a] - result[b] for a, b in zip(p, p_ref)])
