"""FMI 2.0 co-simulation slave ``TaskSpaceController``: a thin map from FMI variables to
:class:`fmu_controller.controller.TaskSpaceControllerCore` (no equation is written here).

Timing: at every communication point the outputs are the control law applied to
the inputs and integral state of that moment (computed when read, after the
inputs were set). ``doStep(t, h)`` integrates the error at ``t`` over ``h``.
"""
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.controller_slave import INPUTS, TASK_SPACE_VARIABLES
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # the loader looks for "class X(Fmi2Slave):"
from fmu_plant.fmi_params import arm_params_from


class TaskSpaceController(Fmi2Slave):
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13)."""

    description = "Task-space controller: non-linear compensation plus LQR-PI per axis x, y, z"
    VARIABLES = TASK_SPACE_VARIABLES
    # u = a_ref + g_pos (p - p_ref) + g_vel (v - v_ref) + K_I z: every input, like tau
    OUTPUT_DEPENDENCIES = {**Fmi2Slave.OUTPUT_DEPENDENCIES, "u": INPUTS}
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    DEFAULTS = ControllerConfig()

    def _parameter_default(self, base):
        return (0.0, 0.0, 0.0) if base == "K_I" else getattr(self.DEFAULTS, base)

    def _config(self, values) -> ControllerConfig:
        vec = lambda n: tuple(values[f"{n}[{i}]"] for i in (1, 2, 3))  # noqa: E731
        return ControllerConfig(
            dx_max=vec("dx_max"), dv_max=vec("dv_max"), u_max=vec("u_max"),
            zeta_min=values["zeta_min"], integral=vec("integral"),
            K_I=tuple(None if x == 0.0 else x for x in vec("K_I")), feedforward=values["feedforward"],
            tau_max=vec("tau_max"), anti_windup=values["anti_windup"], singular_tol=values["singular_tol"],
            nominal=arm_params_from(values, prefix="nominal.", tau_max=vec("tau_max")))
