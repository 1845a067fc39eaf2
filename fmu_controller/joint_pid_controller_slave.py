"""FMI 2.0 co-simulation slave ``JointPidController``: a drop-in replacement for TaskSpaceController
(the same inputs, and ``tau``) that controls each joint on its own error, a thin map to
:class:`fmu_controller.joint_controller.JointControllerCore` (no equation is written here)."""
from fmu_controller.controller_slave import JOINT_PID_VARIABLES
from fmu_controller.controller_slave import ControllerSlave as Fmi2Slave  # the loader looks for "class X(Fmi2Slave):"
from fmu_controller.joint_controller import LAWS, JointControllerConfig, JointControllerCore
from fmu_plant.arm import InvalidParameterError
from fmu_plant.fmi_params import arm_params_from


class JointPidController(Fmi2Slave):
    """Joint-space baseline: inverse kinematics of the reference, then PID (no model) or computed torque per joint."""

    description = "Joint-space controller: IK of the task-space reference, then PID or computed torque per joint"
    VARIABLES = JOINT_PID_VARIABLES
    # q_ref is the IK of p_ref alone
    OUTPUT_DEPENDENCIES = {**Fmi2Slave.OUTPUT_DEPENDENCIES, "q_ref": ("p_ref",)}
    INITIAL_DEPENDENCIES = {**Fmi2Slave.INITIAL_DEPENDENCIES,
                            "q_ref": ("elbow", "nominal.h0", "nominal.l2", "nominal.l3")}
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore
    DEFAULTS = JointControllerConfig()

    def _parameter_default(self, base):
        if base in ("kp", "kd", "ki", "ct.kp", "ct.kd", "ct.ki"):
            return (0.0, 0.0, 0.0)
        return getattr(self.DEFAULTS, base)

    def _config(self, values) -> JointControllerConfig:
        vec = lambda n: tuple(values[f"{n}[{i}]"] for i in (1, 2, 3))  # noqa: E731
        law = values["law"]
        used, unused = ("", "ct.") if law == "pid" else ("ct.", "")
        for g in ("kp", "kd", "ki"):                    # a gain of the other law would have no effect
            for i, x in enumerate(vec(unused + g), start=1):
                if x != 0.0 and law in LAWS:
                    raise InvalidParameterError(f"{unused}{g}[{i}] = {x!r} has no effect with law = {law!r} "
                                                f"(it uses {used}{g})")
        gains = {g: tuple(None if x == 0.0 else x for x in vec(used + g)) for g in ("kp", "kd", "ki")}
        return JointControllerConfig(
            law=law, elbow=values["elbow"], omega=values["omega"], zeta=values["zeta"],
            m_load_max=values["m_load_max"], **gains, integral=vec("integral"),
            feedforward=values["feedforward"], tau_max=vec("tau_max"), anti_windup=values["anti_windup"],
            singular_tol=values["singular_tol"],
            nominal=arm_params_from(values, prefix="nominal.", tau_max=vec("tau_max")))
