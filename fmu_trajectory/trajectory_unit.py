"""What the trajectory FMU declares, whatever its FMI kind: :func:`trajectory_declaration`, the references in base
x, y, z or along an arm's task axes, with their parameters' start values.

Imports :mod:`fmu_common` (no FMI adapter) and the trajectory's modules.
"""
from __future__ import annotations

import functools

from fmu_common.model_description import UnitDeclaration
from fmu_common.params import vec
from fmu_trajectory.parameters import TRAJECTORY_TABLE
from fmu_trajectory.trajectory import BASE_AXES      # the references' coordinates

__all__ = ["TRAJECTORY_VARIABLES", "START", "DESCRIPTION", "trajectory_variables", "trajectory_declaration"]

START = TRAJECTORY_TABLE.values()   # the parameters' start values: the defaults of TrajectoryConfig
DESCRIPTION = "Reference of exp1 (square on a conveyor) or exp2 (1 m lift), chosen by 'scenario'"


def trajectory_variables(axes: tuple = BASE_AXES, labels: tuple | None = None) -> list:
    """The parameters, then ``p_ref``, ``v_ref``, ``a_ref`` of ``len(axes)`` entries each (``labels``: the words
    their descriptions end in, None: the indices)."""
    m = len(axes)
    return [
        *TRAJECTORY_TABLE.variables(),
        *vec("p_ref", "output", "m", "reference tip position", size=m, labels=labels),
        *vec("v_ref", "output", "m/s", "reference tip velocity", size=m, labels=labels),
        *vec("a_ref", "output", "m/s2", "reference tip acceleration", size=m, labels=labels),
    ]


TRAJECTORY_VARIABLES = trajectory_variables()


def trajectory_declaration(axes=None, start=()) -> UnitDeclaration:
    """What the trajectory FMU declares: the references in base x, y, z (``axes`` None: the paper's TaskTrajectory,
    with its description), or their components along ``axes`` (names of :data:`BASE_AXES`, e.g. ``("x", "z")``:
    ``m = len(axes)`` entries each, labelled by the axis), with the parameters starting at ``start`` (``(name,
    value)`` pairs, e.g. a described arm's lift from the tip of its start pose) where it names them, else at the
    defaults. No output depends on an input (there are none); the default experiment stops at 5 s.

    Raises
    ------
    ValueError
        ``axes`` empty, repeated or naming an axis other than x, y, z; ``start`` naming no parameter.
    InvalidParameterError
        A start value out of its parameter's bounds.
    """
    if axes is None:
        return _paper()
    axes = tuple(axes)
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= set(BASE_AXES):
        raise ValueError(f"task axes must be distinct names of {BASE_AXES}, got {axes!r}")
    start = tuple((str(k), v) for k, v in start)
    unknown = sorted(k for k, _ in start if k not in START)
    if unknown:
        raise ValueError(f"start values of unknown trajectory parameters {unknown}; known: {sorted(START)}")
    return _along(axes, start)


@functools.cache
def _paper() -> UnitDeclaration:
    return UnitDeclaration(TRAJECTORY_VARIABLES, START, default_stop=5.0, description=DESCRIPTION)


@functools.cache
def _along(axes: tuple, start: tuple) -> UnitDeclaration:
    values = {**START, **dict(start)}
    TRAJECTORY_TABLE.config(values)       # the start values are checked as any other values
    return UnitDeclaration(trajectory_variables(axes, axes), values, default_stop=5.0)
