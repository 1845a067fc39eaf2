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
        Var("payload_estimation", "parameter", None, "estimate the payload mass at the tip online and add it "
            "to the model of eq. (7)", bool),
        Var("estimator_bandwidth", "parameter", "rad/s", "payload estimator bandwidth lambda_m, >= 0; "
            "0 takes the rule sqrt(-g_pos) of the slowest axis"),
        Var("regressor_bandwidth", "parameter", "rad/s", "bandwidth of the estimator's regressor filter, >= 0; "
            "0 takes 5 lambda_m"),
        Var("m_load_hat0", "parameter", "kg", "initial payload estimate, in [m_load_hat_min, m_load_hat_max]"),
        Var("m_load_hat_min", "parameter", "kg", "lower bound of the payload estimate, >= 0"),
        Var("m_load_hat_max", "parameter", "kg", "upper bound of the payload estimate, >= m_load_hat0"),
        *NOMINAL,
        *INPUT_VARIABLES,
        *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
        *vec("e", "output", "m", "task position error p - p_ref"),
        *vec("u", "output", "m/s2", "commanded task acceleration"),
        Var("m_load_hat", "output", "kg", "payload estimate used in tau (0 without payload_estimation)"),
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
            nominal=arm_params_from(v, prefix="nominal.", tau_max=self.vector("tau_max")),
            payload_estimation=v["payload_estimation"], estimator_bandwidth=v["estimator_bandwidth"],
            regressor_bandwidth=v["regressor_bandwidth"], m_load_hat0=v["m_load_hat0"],
            m_load_hat_min=v["m_load_hat_min"], m_load_hat_max=v["m_load_hat_max"])

    def _all_outputs(self):
        if self._y is None:
            y = super()._all_outputs()
            y["m_load_hat"] = self._out.m_load_hat
        return self._y

    def _internal_state(self):
        # the core's whole state: the integral and, with estimation on, the estimator's
        state = super()._internal_state()
        state["z"] = list(self.core.get_state()) if self.core is not None else None
        return state
