"""The FMI side of the trajectory FMU: its variables and the slave class that maps them to
:mod:`fmu_trajectory.trajectory` (no equation is written here).

The script ``task_trajectory_slave.py`` only names the FMU: pythonfmu 0.7 executes that file
again at every instantiation and keeps what its class body creates (``docs/reliability.md``).
"""
from dataclasses import fields

from fmu_common.slave import SlaveBase, Var, vec
from fmu_trajectory.trajectory import SquareOnConveyor, VerticalLift, make_trajectory

_UNITS = {"x0": "m", "y0": "m", "z0": "m", "side": "m", "speed": "m/s", "conveyor": "m/s",
          "t_start": "s", "accel": "m/s2", "t_acc": "s", "t_cruise": "s"}
_DOC = {"x0": "start x", "y0": "start y", "z0": "start z", "side": "side of the square",
        "speed": "speed along the square relative to the workpiece", "conveyor": "conveyor speed along +y",
        "t_start": "time the motion starts", "accel": "acceleration of the lift",
        "t_acc": "duration of the acceleration and of the deceleration", "t_cruise": "duration at constant speed"}
_MIN = {"side": 0.0, "t_start": 0.0, "t_acc": 0.0, "t_cruise": 0.0}
PREFIX = {"exp1": ("square", SquareOnConveyor), "exp2": ("lift", VerticalLift)}

TRAJECTORY_VARIABLES = [
    Var("scenario", "parameter", None, "which reference: 'exp1' (square on a conveyor) or 'exp2' (lift)", str),
    *(Var(f"{prefix}.{f.name}", "parameter", _UNITS[f.name], f"{scenario}: {_DOC[f.name]}", min=_MIN.get(f.name))
      for scenario, (prefix, cls) in PREFIX.items() for f in fields(cls)),
    *vec("p_ref", "output", "m", "reference tip position"),
    *vec("v_ref", "output", "m/s", "reference tip velocity"),
    *vec("a_ref", "output", "m/s2", "reference tip acceleration"),
]

_OUTPUT_NAMES = tuple(f"{base}[{i}]" for base in ("p_ref", "v_ref", "a_ref") for i in (1, 2, 3))


class TrajectorySlave(SlaveBase):
    """Task-space reference p_ref, v_ref, a_ref of the paper's experiments (a function of time only)."""

    VARIABLES = TRAJECTORY_VARIABLES
    OUTPUT_DEPENDENCIES = {}          # no inputs
    DEFAULT_STOP = 5.0

    def __init__(self, **kwargs):
        self._y, self._y_time = None, None   # outputs at the time _y_time
        super().__init__(**kwargs)

    def default_value(self, var):
        if var.name == "scenario":
            return "exp2"
        prefix, field = var.name.split(".")
        cls = next(c for p, c in PREFIX.values() if p == prefix)
        return getattr(cls(), field)

    def _build_core(self, values):
        scenario = values["scenario"]
        if scenario not in PREFIX:
            raise ValueError(f"scenario must be one of {sorted(PREFIX)}, got {scenario!r}")
        prefix, cls = PREFIX[scenario]
        return make_trajectory(scenario, **{f.name: values[f"{prefix}.{f.name}"] for f in fields(cls)})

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
        return dict(zip(_OUTPUT_NAMES, (*p_ref, *v_ref, *a_ref)))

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
