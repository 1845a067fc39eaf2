"""FMI 2.0 co-simulation slave ``JointPidController``: a drop-in replacement for TaskSpaceController
(the same inputs, and ``tau``) that controls each joint on its own error, a thin map to
:class:`fmu_controller.joint_controller.JointControllerCore` (no equation is written here)."""
from fmu_common.slave import SlaveBase as Fmi2Slave  # pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_common.slave import Var, vec
from fmu_controller.joint_controller import JointControllerConfig, JointControllerCore
from fmu_plant.fmi_params import ARM_PARAMETERS, arm_defaults, arm_params_from

_C = JointControllerConfig()

NOMINAL = [Var(f"nominal.{v.name}", v.causality, v.unit, f"nominal model: {v.description}", v.kind)
           for v in ARM_PARAMETERS if not v.name.startswith("tau_max")]


class JointPidController(Fmi2Slave):
    """Joint-space baseline: inverse kinematics of the reference, then PID (no model) or computed torque per joint."""

    description = "Joint-space controller: IK of the task-space reference, then PID or computed torque per joint"
    VARIABLES = [
        Var("law", "parameter", None, "control law: 'pid' (no model) or 'computed-torque' (nominal model)", str),
        Var("elbow", "parameter", None, "inverse-kinematics branch: 'up' (q3 < 0) or 'down' (q3 > 0)", str),
        Var("omega", "parameter", "1/s", "design bandwidth per joint"),
        Var("zeta", "parameter", "1", "design relative damping per joint"),
        Var("m_load_max", "parameter", "kg", "largest payload assumed when tuning the PID for the worst case"),
        *vec("kp", "parameter", None, "proportional gain of joint, 0: tuned (pid: N.m/rad, computed torque: 1/s2)"),
        *vec("kd", "parameter", None, "derivative gain of joint, 0: tuned (pid: N.m.s/rad, computed torque: 1/s)"),
        *vec("ki", "parameter", None, "integral gain of joint, 0: tuned (pid: N.m/(rad.s), computed torque: 1/s3)"),
        *vec("integral", "parameter", None, "integral action on joint", bool),
        Var("feedforward", "parameter", None, "joint acceleration feedforward (computed torque)", bool),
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
        *vec("q_ref", "output", "rad", "joint reference from inverse kinematics"),
    ]
    OUTPUT_DEPENDS_ON_INPUTS = True
    INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")

    def __init__(self, **kwargs):
        self.core = None
        self._out = None
        self._last_valid = {}
        super().__init__(**kwargs)

    def default_value(self, var):
        name = var.name
        if name.startswith("nominal."):
            return arm_defaults(_C.nominal)[name[len("nominal."):]]
        base, _, idx = name.partition("[")
        if base in self.INPUTS:
            if base == "q":
                return (0.0, 0.78, -2.06)[int(idx[0]) - 1]
            if base == "p_ref":
                return (0.8, 0.0, 0.6)[int(idx[0]) - 1]
            return 0.0
        if base in ("kp", "kd", "ki"):
            return 0.0
        v = getattr(_C, base)
        return v[int(idx[0]) - 1] if idx else v

    def _config(self) -> JointControllerConfig:
        v = self.values
        auto = lambda n: tuple(None if g == 0.0 else g for g in self.vector(n))  # noqa: E731
        return JointControllerConfig(
            law=v["law"], elbow=v["elbow"], omega=v["omega"], zeta=v["zeta"], m_load_max=v["m_load_max"],
            kp=auto("kp"), kd=auto("kd"), ki=auto("ki"), integral=self.vector("integral"),
            feedforward=v["feedforward"], tau_max=self.vector("tau_max"), anti_windup=v["anti_windup"],
            singular_tol=v["singular_tol"],
            nominal=arm_params_from(v, prefix="nominal.", tau_max=self.vector("tau_max")))

    def _build(self):
        self.core = JointControllerCore(self._config())
        self._out = None

    def _inputs_changed(self, name):
        self._out = None

    def _compute(self):
        if self._out is None:
            core = self.core if self.core is not None else JointControllerCore(self._config())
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
        return {"z": list(self.core.z) if self.core is not None else None, "last_valid": dict(self._last_valid)}

    def _restore_internal(self, state):
        self._last_valid = dict(state["last_valid"])
        self._out = None
        if state["z"] is None:
            self.core = None
            return
        if self.core is None:
            self.core = JointControllerCore(self._config())
        self.core.set_state(state["z"])
        self.core.last = None
