"""FMI 2.0 co-simulation slave ``TaskSpaceController``: a thin map from FMI variables to
:class:`fmu_controller.controller.TaskSpaceControllerCore` (no equation is written here).

Timing: at every communication point the outputs are the control law applied to
the inputs and integral state of that moment (computed when read, after the
inputs were set). ``doStep(t, h)`` integrates the error at ``t`` over ``h``.
"""
from fmu_common.slave import SlaveBase as Fmi2Slave  # pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_common.slave import Var, vec
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_plant.fmi_params import ARM_PARAMETERS, arm_defaults, arm_params_from

_C = ControllerConfig()

NOMINAL = [Var(f"nominal.{v.name}", v.causality, v.unit, f"nominal model: {v.description}", v.kind)
           for v in ARM_PARAMETERS if not v.name.startswith("tau_max")]


class TaskSpaceController(Fmi2Slave):
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13)."""

    description = "Task-space controller: non-linear compensation plus LQR-PI per axis x, y, z"
    VARIABLES = [
        *vec("dx_max", "parameter", "m", "maximum acceptable position deviation (Bryson weight)"),
        *vec("dv_max", "parameter", "m/s", "maximum acceptable velocity deviation, INF for none", allow_inf=True),
        *vec("u_max", "parameter", "m/s2", "maximum acceptable feedback acceleration"),
        Var("zeta_min", "parameter", "1", "minimum relative damping per axis (0: as designed, 1: no overshoot)"),
        *vec("integral", "parameter", None, "integral action on axis", bool),
        *vec("K_I", "parameter", "1/s3", "integral gain on axis, < 0; 0 takes the rule g^2/(5 g_vel)"),
        Var("feedforward", "parameter", None, "acceleration feedforward (eq. 13)", bool),
        *vec("tau_max", "parameter", "N.m", "torque limit assumed for anti-windup, joint"),
        Var("anti_windup", "parameter", None, "hold the integrators while a torque exceeds tau_max", bool),
        Var("singular_tol", "parameter", "1", "reject poses with r/(l2+l3) or |sin q3| below this"),
        *NOMINAL,
        *vec("q", "input", "rad", "measured joint angle"),
        *vec("qd", "input", "rad/s", "measured joint velocity"),
        *vec("p_ref", "input", "m", "reference tip position"),
        *vec("v_ref", "input", "m/s", "reference tip velocity"),
        *vec("a_ref", "input", "m/s2", "reference tip acceleration"),
        *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
        *vec("e", "output", "m", "task position error p - p_ref"),
        *vec("u", "output", "m/s2", "commanded task acceleration"),
    ]
    OUTPUT_DEPENDS_ON_INPUTS = True
    INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")

    def __init__(self, **kwargs):
        self.core = None
        self._out = None       # ControlOutput at the current inputs and state, or None
        self._last_valid = {}
        super().__init__(**kwargs)

    def default_value(self, var):
        name = var.name
        if name.startswith("nominal."):
            return arm_defaults(_C.nominal)[name[len("nominal."):]]
        base, _, idx = name.partition("[")
        if base in ("q", "qd", "p_ref", "v_ref", "a_ref"):
            if base == "q":  # a regular pose, so that the initial outputs exist
                return (0.0, 0.78, -2.06)[int(idx[0]) - 1]
            if base == "p_ref":
                return (0.8, 0.0, 0.6)[int(idx[0]) - 1]
            return 0.0
        if base == "K_I":
            return 0.0
        v = getattr(_C, base)
        return v[int(idx[0]) - 1] if idx else v

    def _config(self) -> ControllerConfig:
        v = self.values
        k = self.vector("K_I")
        return ControllerConfig(
            dx_max=self.vector("dx_max"), dv_max=self.vector("dv_max"), u_max=self.vector("u_max"),
            zeta_min=v["zeta_min"], integral=self.vector("integral"),
            K_I=tuple(None if x == 0.0 else x for x in k), feedforward=v["feedforward"],
            tau_max=self.vector("tau_max"), anti_windup=v["anti_windup"], singular_tol=v["singular_tol"],
            nominal=arm_params_from(v, prefix="nominal.", tau_max=self.vector("tau_max")))

    def _build(self):
        self.core = TaskSpaceControllerCore(self._config())
        self._out = None

    def _inputs_changed(self, name):
        self._out = None

    def _compute(self):
        if self._out is None:
            core = self.core if self.core is not None else TaskSpaceControllerCore(self._config())
            self._out = core.output(*(self.vector(n) for n in self.INPUTS))
        return self._out

    def _output(self, name):
        base, i = name[:-3], int(name[-2]) - 1
        value = getattr(self._compute(), base)[i]
        self._last_valid[name] = value
        return value

    def _fallback_output(self, name):
        return self._last_valid.get(name, 0.0)

    def _advance(self, t, h):
        self._compute()
        self.core.advance(h)
        self._out = None

    def _internal_state(self):
        return {"z": list(self.core.z) if self.core is not None else None,
                "last_valid": dict(self._last_valid)}

    def _restore_internal(self, state):
        self._last_valid = dict(state["last_valid"])
        self._out = None
        if state["z"] is None:
            self.core = None
            return
        if self.core is None:
            self.core = TaskSpaceControllerCore(self._config())
        self.core.set_state(state["z"])
        self.core.last = None

