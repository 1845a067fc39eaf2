"""Task-space reference trajectories of the paper's two experiments.

Each trajectory is a constant object with a pure ``evaluate(t) -> (p, v, a)``
(position m, velocity m/s, acceleration m/s^2; 3-tuples in base x, y, z), written
without branches against the array namespace ``xp`` (:mod:`fmu_common.xp`), so that
:mod:`fmu_trajectory.kernel` generates its C. Imports ``fmu_common`` only.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, bounded, check_fields
from fmu_common.errors import InvalidParameterError
from fmu_common.xp import MATH, ArrayNamespace

__all__ = ["BASE_AXES", "SquareOnConveyor", "VerticalLift", "TRAJECTORIES", "TRAJECTORY_RULES", "make_trajectory"]

BASE_AXES = ("x", "y", "z")
"""The references' coordinates: every trajectory's ``p``, ``v``, ``a`` have one entry per axis, in this order."""


# the conditions that relate a trajectory's parameters to each other (fmu_common.rules), checked by the trajectory
# and traced into the C unit's checks (fmu_trajectory.cmodel); none today: each parameter's own bounds are its field's
TRAJECTORY_RULES = {"exp1": (), "exp2": ()}


def _check(obj, kind: str) -> None:
    check_fields(obj)                            # the declared bounds (also the FMU's: fmu_trajectory.parameters)
    for rule in TRAJECTORY_RULES[kind]:
        rule.check(*(getattr(obj, n) for n in rule.names))


# exp1's edges k = 0 .. 4: (corner y, corner z, direction y, direction z) of the unit square, then at rest
_EDGES = ((0.0, 0.0, 0.0, 1.0), (0.0, 1.0, 1.0, 0.0), (1.0, 1.0, 0.0, -1.0), (1.0, 0.0, -1.0, 0.0),
          (0.0, 0.0, 0.0, 0.0))




@dataclass(frozen=True)
class SquareOnConveyor:
    """Experiment 1: the tip traces a square on a workpiece carried by a conveyor.

    Relative to the workpiece the tip moves at ``speed`` along the square's
    edges in the y-z plane (up +z, then +y, then down, then back -y); the
    workpiece moves at ``conveyor`` (m/s, along +y). After the last corner the
    reference rests on the workpiece's start corner and moves with it. At the
    corners the reference velocity jumps: the true acceleration is a Dirac
    impulse, which ``a`` does not represent (it is 0; the paper's experiment 1
    uses no feedforward), so ``a_lead`` (as :class:`VerticalLift`'s) changes nothing.
    """

    x0: float = bounded(1.0)
    y0: float = bounded(-0.25)
    z0: float = bounded(0.65)
    side: float = bounded(0.3, bounds=POSITIVE)
    speed: float = bounded(0.3, bounds=POSITIVE)
    conveyor: float = bounded(0.1)
    t_start: float = bounded(0.0, bounds=NON_NEGATIVE)
    a_lead: float = bounded(0.0, bounds=NON_NEGATIVE)
    xp: ClassVar[ArrayNamespace] = MATH

    def __post_init__(self):
        _check(self, "exp1")

    @property
    def edge_time(self) -> float:
        return self.side / self.speed

    @property
    def corner_times(self) -> tuple[float, ...]:
        """The start and the four instants where the reference velocity jumps."""
        T = self.edge_time
        return tuple(self.t_start + k * T for k in range(5))

    def evaluate(self, t: float):
        tt = t - self.t_start
        dy, dz, vy, vz, conv = self.xp.select((tt <= 0.0,), _RESTING, _moving, self, tt)
        yc = self.y0 + self.conveyor * self.xp.maximum(tt, 0.0)
        return ((self.x0, yc + dy, self.z0 + dz), (0.0, vy + conv, vz), (0.0, 0.0, 0.0))



def _moving(self: SquareOnConveyor, tt) -> tuple:
    """exp1's offsets and velocities ``(dy, dz, vy, vz, conveyor)`` at ``tt > 0`` after the start."""
    xp, s, T = self.xp, self.speed, self.edge_time
    # the edge k: min(int(tt // T), 4) as a float (integral; min's tie keeps the quotient, equal to 4)
    k = xp.minimum(tt // T, 4.0)
    cy, cz, ey, ez = xp.take(_EDGES, k)     # the edge's corner and direction relative to the workpiece
    r = xp.where(k < 4.0, tt - k * T, 0.0)
    return self.side * cy + s * r * ey, self.side * cz + s * r * ez, s * ey, s * ez, self.conveyor


_RESTING = (lambda self, tt: (0.0, 0.0, 0.0, 0.0, 0.0),)


@dataclass(frozen=True)
class VerticalLift:
    """Experiment 2: lift 1.0 m in z with a trapezoidal velocity profile.

    The acceleration reference is ``accel`` for ``t_acc``, 0 for ``t_cruise``,
    ``-accel`` for ``t_acc``, then 0 (the paper: 10 m/s^2, 0.05 s, 1.95 s).
    ``a_lead`` (s, >= 0) outputs the acceleration reference that far ahead of the
    position and velocity: ``a(t + a_lead)``. A Jacobi master delays the
    controller's torque by one step ``h``; with ``a_lead = h`` the feedforward's
    steps reach the arm when the reference takes them (0: none, the paper's).
    """

    x0: float = bounded(0.8)
    y0: float = bounded(0.0)
    z0: float = bounded(0.6)
    accel: float = bounded(10.0)
    t_acc: float = bounded(0.05, bounds=POSITIVE)
    t_cruise: float = bounded(1.95, bounds=NON_NEGATIVE)
    t_start: float = bounded(0.0, bounds=NON_NEGATIVE)
    a_lead: float = bounded(0.0, bounds=NON_NEGATIVE)
    xp: ClassVar[ArrayNamespace] = MATH

    def __post_init__(self):
        _check(self, "exp2")

    @property
    def height(self) -> float:
        """Total lift, m."""
        return self.accel * self.t_acc * (self.t_acc + self.t_cruise)

    @property
    def t_end_motion(self) -> float:
        return self.t_start + 2.0 * self.t_acc + self.t_cruise

    def evaluate(self, t: float):
        tt = t - self.t_start
        z, v, _ = self._phase(tt)
        a = self._phase(tt + self.a_lead)[2]       # a_lead = 0: tt itself, the same bits
        return ((self.x0, self.y0, self.z0 + z), (0.0, 0.0, v), (0.0, 0.0, a))

    def _phase(self, tt):
        """``(z, v, a)`` at ``tt`` after the start: at rest, accelerating, cruising, decelerating, lifted."""
        ta, tc = self.t_acc, self.t_cruise
        return self.xp.select((tt <= 0.0, tt < ta, tt < ta + tc, tt < 2 * ta + tc), _PHASES, _lifted, self, tt)


# exp2's (z, v, a) in its phases: at rest, accelerating, cruising, decelerating; then lifted
def _accelerating(self: VerticalLift, tt) -> tuple:
    A = self.accel
    return 0.5 * A * tt * tt, A * tt, A


def _cruising(self: VerticalLift, tt) -> tuple:
    A, ta = self.accel, self.t_acc
    vmax = A * ta
    return 0.5 * A * ta * ta + vmax * (tt - ta), vmax, 0.0


def _decelerating(self: VerticalLift, tt) -> tuple:
    A, ta, tc = self.accel, self.t_acc, self.t_cruise
    vmax = A * ta
    r = tt - ta - tc
    return 0.5 * A * ta * ta + vmax * tc + vmax * r - 0.5 * A * r * r, vmax - A * r, -A


def _lifted(self: VerticalLift, _) -> tuple:
    return self.height, 0.0, 0.0


_PHASES = (lambda self, tt: (0.0, 0.0, 0.0), _accelerating, _cruising, _decelerating)


TRAJECTORIES = {"exp1": SquareOnConveyor, "exp2": VerticalLift}


def make_trajectory(kind: str, **params):
    """A trajectory by name (``exp1``: square on conveyor, ``exp2``: lift)."""
    try:
        cls = TRAJECTORIES[kind]
    except KeyError:
        raise InvalidParameterError(f"trajectory must be one of {sorted(TRAJECTORIES)}, got {kind!r}") from None
    names = {f.name for f in fields(cls)}
    for k in params:
        if k not in names:
            raise InvalidParameterError(f"unknown {kind} trajectory parameter {k!r}; known: {sorted(names)}")
    return cls(**params)
