"""FMI 2.0 co-simulation slave ``JointPidController``: a drop-in replacement for TaskSpaceController
(the same inputs, and ``tau``) that controls each joint on its own error, a thin map to
:class:`fmu_controller.joint_controller.JointControllerCore` (no equation is written here)."""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
from fmu_common.slave import Var, vec
from fmu_controller.controller_slave import INPUT_VARIABLES, NOMINAL
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # the loader looks for "class X(Fmi2Slave):"
from fmu_controller.joint_controller import JointControllerConfig, JointControllerCore
from fmu_plant.fmi_params import arm_params_from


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
        *INPUT_VARIABLES,
        *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
        *vec("e", "output", "m", "task position error p - p_ref"),
        *vec("q_ref", "output", "rad", "joint reference from inverse kinematics"),
    ]
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore
    DEFAULTS = JointControllerConfig()

    def _parameter_default(self, base):
        return (0.0, 0.0, 0.0) if base in ("kp", "kd", "ki") else getattr(self.DEFAULTS, base)

    def _config(self) -> JointControllerConfig:
        v = self.values
        auto = lambda n: tuple(None if g == 0.0 else g for g in self.vector(n))  # noqa: E731
        return JointControllerConfig(
            law=v["law"], elbow=v["elbow"], omega=v["omega"], zeta=v["zeta"], m_load_max=v["m_load_max"],
            kp=auto("kp"), kd=auto("kd"), ki=auto("ki"), integral=self.vector("integral"),
            feedforward=v["feedforward"], tau_max=self.vector("tau_max"), anti_windup=v["anti_windup"],
            singular_tol=v["singular_tol"],
            nominal=arm_params_from(v, prefix="nominal.", tau_max=self.vector("tau_max")))
