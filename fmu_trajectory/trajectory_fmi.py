"""The FMI side of the trajectory FMU: its variables and the slave class that maps them to
:mod:`fmu_trajectory.trajectory` (no equation is written here).

:class:`TrajectorySlave` outputs the references in base x, y, z; :func:`task_trajectory` the same slave whose
outputs are the components of an arm's task axes (a planar chain's x, z). The scripts
``task_trajectory_slave.py`` and ``described_trajectory_slave.py`` only name the FMU: pythonfmu 0.7 executes
such a file again at every instantiation and keeps what its class body creates (``docs/reliability.md``).

Imports :mod:`fmu_common` and the trajectory's modules.
"""
import functools
from operator import itemgetter

from fmu_common.params import vec
from fmu_common.slave import SlaveBase
from fmu_trajectory.parameters import TRAJECTORY_TABLE
from fmu_trajectory.trajectory import BASE_AXES      # the references' coordinates

TRAJECTORY_VARIABLES = [
    *TRAJECTORY_TABLE.variables(),
    *vec("p_ref", "output", "m", "reference tip position", size=len(BASE_AXES)),
    *vec("v_ref", "output", "m/s", "reference tip velocity", size=len(BASE_AXES)),
    *vec("a_ref", "output", "m/s2", "reference tip acceleration", size=len(BASE_AXES)),
]
_START = TRAJECTORY_TABLE.values()   # the parameters' start values: the defaults of TrajectoryConfig


class TrajectorySlave(SlaveBase):
    """Task-space reference p_ref, v_ref, a_ref of the paper's experiments (a function of time only)."""

    VARIABLES = TRAJECTORY_VARIABLES
    START = _START                    # the parameters' start values
    OUTPUT_DEPENDENCIES = {}          # no inputs
    DEFAULT_STOP = 5.0

    def __init__(self, **kwargs):
        self._y, self._y_time = None, None   # outputs at the time _y_time
        super().__init__(**kwargs)

    def default_value(self, var):
        return self.START[var.name]

    def _build_core(self, values):
        return TRAJECTORY_TABLE.config(values).reference

    def _inputs_changed(self, names):
        self._y_time = None

    def _all_outputs(self):
        if self.core is None:               # before initialisation: parameters may change
            return self._values_at(self._build_core(self.values), self.time)
        if self._y_time != self.time:             # all outputs at this time, once
            self._y, self._y_time = self._values_at(self.core, self.time), self.time
        return self._y

    @staticmethod
    def _values_at(traj, t):
        p_ref, v_ref, a_ref = traj.evaluate(t)
        return (*p_ref, *v_ref, *a_ref)

    def _advance(self, t, h):
        pass  # the reference is a function of time only; the base class keeps the time

    def _internal_state(self):
        return {}

    def _check_internal(self, internal):
        if internal != {}:
            raise ValueError(f"the trajectory has no internal state, got {internal!r}")
        return internal

    def _restore_internal(self, core, internal):
        self._y_time = None


def task_trajectory(axes, start=()) -> type:
    """:class:`TrajectorySlave` whose outputs ``p_ref``, ``v_ref``, ``a_ref`` are the references' components along
    ``axes`` (names of :data:`BASE_AXES`, e.g. ``("x", "z")``: ``m = len(axes)`` entries each), and whose
    parameters start at ``start`` (``(name, value)`` pairs, e.g. a described arm's lift from the tip of its start
    pose) where it names them, else at the defaults; one class per ``axes``, ``start`` and process.

    Raises
    ------
    ValueError
        ``axes`` empty, repeated or naming an axis other than x, y, z; ``start`` naming no parameter.
    InvalidParameterError
        A start value out of its parameter's bounds.
    """
    axes = tuple(axes)
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= set(BASE_AXES):
        raise ValueError(f"task axes must be distinct names of {BASE_AXES}, got {axes!r}")
    start = tuple((str(k), v) for k, v in start)
    unknown = sorted(k for k, _ in start if k not in _START)
    if unknown:
        raise ValueError(f"start values of unknown trajectory parameters {unknown}; known: {sorted(_START)}")
    return _task_trajectory(axes, start)


@functools.cache
def _task_trajectory(axes: tuple, start: tuple = ()) -> type:
    values = {**_START, **dict(start)}
    TRAJECTORY_TABLE.config(values)       # the start values are checked as any other values
    m, idx = len(axes), tuple(BASE_AXES.index(a) for a in axes)
    pick = itemgetter(*idx) if m > 1 else (lambda v: (v[idx[0]],))
    variables = [
        *TRAJECTORY_TABLE.variables(),
        *vec("p_ref", "output", "m", "reference tip position", size=m, labels=axes),
        *vec("v_ref", "output", "m/s", "reference tip velocity", size=m, labels=axes),
        *vec("a_ref", "output", "m/s2", "reference tip acceleration", size=m, labels=axes),
    ]

    def values_at(traj, t):
        p_ref, v_ref, a_ref = traj.evaluate(t)
        return (*pick(p_ref), *pick(v_ref), *pick(a_ref))

    return type(f"{''.join(a.upper() for a in axes)}TrajectorySlave", (TrajectorySlave,), {
        "VARIABLES": variables, "AXES": axes, "START": values, "__module__": TrajectorySlave.__module__,
        "_values_at": staticmethod(values_at)})
