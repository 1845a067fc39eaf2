"""FMI 2.0 co-simulation slave ``TaskSpaceController``: a thin map from FMI variables to
:class:`fmu_controller.controller.TaskSpaceControllerCore` (no equation is written here).

Timing: at every communication point the outputs are the control law applied to
the inputs and integral state of that moment (computed when read, after the
inputs were set). ``doStep(t, h)`` integrates the error at ``t`` over ``h``.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
from fmu_common.slave import Var, vec
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.controller_slave import INPUT_VARIABLES, NOMINAL
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # the loader looks for "class X(Fmi2Slave):"
from fmu_plant.fmi_params import arm_params_from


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
        *INPUT_VARIABLES,
        *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
        *vec("e", "output", "m", "task position error p - p_ref"),
        *vec("u", "output", "m/s2", "commanded task acceleration"),
    ]
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    DEFAULTS = ControllerConfig()

    def _parameter_default(self, base):
        return (0.0, 0.0, 0.0) if base == "K_I" else getattr(self.DEFAULTS, base)

    def _config(self) -> ControllerConfig:
        v = self.values
        return ControllerConfig(
            dx_max=self.vector("dx_max"), dv_max=self.vector("dv_max"), u_max=self.vector("u_max"),
            zeta_min=v["zeta_min"], integral=self.vector("integral"),
            K_I=tuple(None if x == 0.0 else x for x in self.vector("K_I")), feedforward=v["feedforward"],
            tau_max=self.vector("tau_max"), anti_windup=v["anti_windup"], singular_tol=v["singular_tol"],
            nominal=arm_params_from(v, prefix="nominal.", tau_max=self.vector("tau_max")))
