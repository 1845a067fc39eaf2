"""FMI 2.0 co-simulation slave ``TaskTrajectory``: the reference of exp1 or exp2, a thin
map from FMI variables to :mod:`fmu_trajectory.trajectory` (no equation is written here)."""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
from dataclasses import fields

from fmu_common.slave import SlaveBase as Fmi2Slave  # pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_common.slave import Var, vec
from fmu_trajectory.trajectory import SquareOnConveyor, VerticalLift, make_trajectory

_UNITS = {"x0": "m", "y0": "m", "z0": "m", "side": "m", "speed": "m/s", "conveyor": "m/s",
          "t_start": "s", "accel": "m/s2", "t_acc": "s", "t_cruise": "s"}
_DOC = {"x0": "start x", "y0": "start y", "z0": "start z", "side": "side of the square",
        "speed": "speed along the square relative to the workpiece", "conveyor": "conveyor speed along +y",
        "t_start": "time the motion starts", "accel": "acceleration of the lift",
        "t_acc": "duration of the acceleration and of the deceleration", "t_cruise": "duration at constant speed"}
PREFIX = {"exp1": ("square", SquareOnConveyor), "exp2": ("lift", VerticalLift)}


def _geometry_vars():
    out = []
    for scenario, (prefix, cls) in PREFIX.items():
        for f in fields(cls):
            out.append(Var(f"{prefix}.{f.name}", "parameter", _UNITS[f.name], f"{scenario}: {_DOC[f.name]}"))
    return out


class TaskTrajectory(Fmi2Slave):
    """Task-space reference p_ref, v_ref, a_ref of the paper's experiments."""

    description = "Reference of exp1 (square on a conveyor) or exp2 (1 m lift), chosen by 'scenario'"
    VARIABLES = [
        Var("scenario", "parameter", None, "which reference: 'exp1' (square on a conveyor) or 'exp2' (lift)", str),
        *_geometry_vars(),
        *vec("p_ref", "output", "m", "reference tip position"),
        *vec("v_ref", "output", "m/s", "reference tip velocity"),
        *vec("a_ref", "output", "m/s2", "reference tip acceleration"),
    ]
    OUTPUT_DEPENDS_ON_INPUTS = False
    DEFAULT_STOP = 5.0

    def __init__(self, **kwargs):
        self.trajectory = None
        self._y, self._y_time = None, None   # outputs at the time _y_time
        super().__init__(**kwargs)

    def default_value(self, var):
        if var.name == "scenario":
            return "exp2"
        prefix, field = var.name.split(".")
        cls = next(c for p, c in PREFIX.values() if p == prefix)
        return getattr(cls(), field)

    def _make(self):
        scenario = self.values["scenario"]
        if scenario not in PREFIX:
            raise ValueError(f"scenario must be one of {sorted(PREFIX)}, got {scenario!r}")
        prefix, cls = PREFIX[scenario]
        return make_trajectory(scenario, **{f.name: self.values[f"{prefix}.{f.name}"] for f in fields(cls)})

    def _build(self):
        self.trajectory = self._make()
        self._y_time = None

    def _all_outputs(self):
        if self.trajectory is None:               # before initialisation: parameters may change
            return self._values_at(self._make(), self.time)
        if self._y_time != self.time:             # all outputs at this time, once
            self._y, self._y_time = self._values_at(self.trajectory, self.time), self.time
        return self._y

    def _output(self, name):
        return self._all_outputs()[name]

    @staticmethod
    def _values_at(traj, t):
        out = {}
        for base, values in zip(("p_ref", "v_ref", "a_ref"), traj.evaluate(t)):
            for i, value in enumerate(values, start=1):
                out[f"{base}[{i}]"] = value
        return out

    def _advance(self, t, h):
        pass  # the reference is a function of time only; the base class keeps the time

    def _internal_state(self):
        return {}

    def _restore_internal(self, state):
        pass
