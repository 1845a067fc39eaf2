"""The pythonfmu adapter of the trajectory: the slave class that maps the declaration of
:mod:`fmu_trajectory.trajectory_unit` to :mod:`fmu_trajectory.trajectory` (no equation is written here).

:class:`TrajectorySlave` outputs the references in base x, y, z; :func:`task_trajectory` the same slave whose
outputs are the components of an arm's task axes (a planar chain's x, z). The scripts
``task_trajectory_slave.py`` and ``described_trajectory_slave.py`` only name the FMU: pythonfmu 0.7 executes
such a file again at every instantiation and keeps what its class body creates (``docs/reliability.md``).

Imports :mod:`fmu_common` (:mod:`fmu_common.slave`: pythonfmu) and the trajectory's modules.
"""
import functools
from operator import itemgetter

from fmu_common.slave import SlaveBase
from fmu_trajectory.parameters import TRAJECTORY_TABLE
from fmu_trajectory.trajectory import BASE_AXES      # the references' coordinates
from fmu_trajectory.trajectory_unit import TRAJECTORY_VARIABLES, trajectory_declaration  # noqa: F401


class TrajectorySlave(SlaveBase):
    """Task-space reference p_ref, v_ref, a_ref of the paper's experiments (a function of time only)."""

    DECLARATION = trajectory_declaration()

    def __init__(self, **kwargs):
        self._y, self._y_time = None, None   # outputs at the time _y_time
        super().__init__(**kwargs)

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
    pose) where it names them, else at the defaults; one class per ``axes``, ``start`` and process. Raises what
    :func:`~fmu_trajectory.trajectory_unit.trajectory_declaration` raises for ``axes`` and ``start``.
    """
    axes, start = tuple(axes), tuple((str(k), v) for k, v in start)
    trajectory_declaration(axes, start)        # checks the axes and the start values
    return _task_trajectory(axes, start)


@functools.cache
def _task_trajectory(axes: tuple, start: tuple) -> type:
    declaration = trajectory_declaration(axes, start)
    m, idx = len(axes), tuple(BASE_AXES.index(a) for a in axes)
    pick = itemgetter(*idx) if m > 1 else (lambda v: (v[idx[0]],))

    def values_at(traj, t):
        p_ref, v_ref, a_ref = traj.evaluate(t)
        return (*pick(p_ref), *pick(v_ref), *pick(a_ref))

    return type(f"{''.join(a.upper() for a in axes)}TrajectorySlave", (TrajectorySlave,), {
        "DECLARATION": declaration, "AXES": axes, "__module__": TrajectorySlave.__module__,
        "_values_at": staticmethod(values_at)})
