"""FMI 2.0 co-simulation slave ``ArmPlant``: a thin map from FMI variables to
:class:`fmu_plant.plant.ArmPlantCore` (no equation is written here)."""
from fmu_common.slave import SlaveBase as Fmi2Slave  # pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_common.slave import Var, vec
from fmu_plant.fmi_params import _D, ARM_PARAMETERS, arm_defaults, arm_params_from
from fmu_plant.plant import ArmPlantCore


class ArmPlant(Fmi2Slave):
    """The 3-joint arm of the paper's Section 4: torques in, joint and tip motion out."""

    description = "3-joint arm (waist, shoulder, elbow) with tip payload; torque-saturated, RK4"
    VARIABLES = [
        *ARM_PARAMETERS,
        *vec("q0", "parameter", "rad", "initial joint angle"),
        *vec("qd0", "parameter", "rad/s", "initial joint velocity"),
        Var("substeps", "parameter", None, "RK4 sub-steps per communication step", int),
        *vec("tau", "input", "N.m", "commanded joint torque (saturated at +-tau_max)"),
        *vec("q", "output", "rad", "joint angle"),
        *vec("qd", "output", "rad/s", "joint velocity"),
        *vec("p", "output", "m", "tip position in base x, y, z"),
        *vec("v", "output", "m/s", "tip velocity in base x, y, z"),
    ]
    OUTPUT_DEPENDS_ON_INPUTS = False
    DEFAULT_STOP = 4.0

    def __init__(self, **kwargs):
        self.core = None
        super().__init__(**kwargs)

    def default_value(self, var):
        d = arm_defaults()
        if var.name in d:
            return d[var.name]
        if var.name == "substeps":
            return 1
        q0 = ArmPlantCore(_D).model.inverse_kinematics((0.8, 0.0, 0.6), elbow="up")
        if var.name.startswith("q0["):
            return float(q0[int(var.name[3]) - 1])
        return 0.0  # qd0, tau

    def _make_core(self) -> ArmPlantCore:
        return ArmPlantCore(arm_params_from(self.values), q0=self.vector("q0"), qd0=self.vector("qd0"),
                            substeps=self.values["substeps"])

    def _build(self):
        self.core = self._make_core()

    def _output(self, name):
        core = self.core if self.core is not None else self._make_core()
        base, i = name[:-3], int(name[-2]) - 1
        x = core.x
        if base == "q":
            return x[i]
        if base == "qd":
            return x[3 + i]
        if base == "p":
            return core.model._p(*x[:3])[i]
        return float(core.outputs().v[i])

    def _advance(self, t, h):
        self.core.step(self.vector("tau"), h)

    def _internal_state(self):
        return {"x": list(self.core.x) if self.core is not None else None}

    def _restore_internal(self, state):
        if state["x"] is None:
            self.core = None
            return
        if self.core is None:
            self.core = self._make_core()
        self.core.x = tuple(state["x"])
