"""The trajectory unit's parameter table (:mod:`fmu_common.params`).

TaskTrajectory holds both references' geometry, ``square.*`` (exp1) and
``lift.*`` (exp2), and ``scenario`` chooses which one is output
(:class:`TrajectoryConfig`).

Imports: :mod:`fmu_common.errors`, :mod:`fmu_common.params`, :mod:`fmu_trajectory.trajectory`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fmu_common.errors import InvalidParameterError
from fmu_common.params import Nested, Param, ParameterTable

from .trajectory import SquareOnConveyor, VerticalLift

__all__ = ["TrajectoryConfig", "TRAJECTORY_TABLE", "SQUARE_TABLE", "LIFT_TABLE", "PREFIX"]

PREFIX = {"exp1": "square", "exp2": "lift"}   # scenario -> the prefix of its geometry's variables

SQUARE_TABLE = ParameterTable(SquareOnConveyor, [
    Param("x0", "m", "start x"),
    Param("y0", "m", "start y"),
    Param("z0", "m", "start z"),
    Param("side", "m", "side of the square"),
    Param("speed", "m/s", "speed along the square relative to the workpiece"),
    Param("conveyor", "m/s", "conveyor speed along +y"),
    Param("t_start", "s", "time the motion starts"),
    Param("a_lead", "s", "a_ref is output this far ahead (a_ref is 0 on the square: changes nothing)"),
])

LIFT_TABLE = ParameterTable(VerticalLift, [
    Param("x0", "m", "start x"),
    Param("y0", "m", "start y"),
    Param("z0", "m", "start z"),
    Param("accel", "m/s2", "acceleration of the lift"),
    Param("t_acc", "s", "duration of the acceleration and of the deceleration"),
    Param("t_cruise", "s", "duration at constant speed"),
    Param("t_start", "s", "time the motion starts"),
    Param("a_lead", "s", "a_ref is output this far ahead of p_ref and v_ref, a(t + a_lead): h compensates a "
          "Jacobi master's one-step delay of the feedforward (0: none)"),
])


@dataclass(frozen=True)
class TrajectoryConfig:
    """TaskTrajectory's parameters: which reference, and both references' geometry."""

    scenario: str = "exp2"
    square: SquareOnConveyor = field(default_factory=SquareOnConveyor)
    lift: VerticalLift = field(default_factory=VerticalLift)

    def __post_init__(self) -> None:
        if self.scenario not in PREFIX:
            raise InvalidParameterError(f"scenario must be one of {sorted(PREFIX)}, got {self.scenario!r}")

    @property
    def reference(self):
        """The chosen reference (a trajectory object with ``evaluate(t)``)."""
        return self.square if self.scenario == "exp1" else self.lift


TRAJECTORY_TABLE = ParameterTable(TrajectoryConfig, [
    Param("scenario", None, "which reference, exp1: the square on a conveyor, exp2: the lift", str,
          choices=tuple(PREFIX)),
    Nested("square", SQUARE_TABLE, "square.", describe="exp1: "),
    Nested("lift", LIFT_TABLE, "lift.", describe="exp2: "),
])
