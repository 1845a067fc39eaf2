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
        self._y = None             # output values of the current state, or None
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
        self._y = None

    def _output(self, name):
        if self._y is None:                       # the outputs of the current state, once
            core = self.core if self.core is not None else self._make_core()
            x = core.x
            y = dict(zip(self._STATE_NAMES, x))
            y.update(zip(("p[1]", "p[2]", "p[3]"), core.model._p(*x[:3])))
            if name.startswith("v["):             # the tip velocity only when asked for
                y.update(zip(("v[1]", "v[2]", "v[3]"), core.outputs().v))
            if self.core is None:                 # parameters may still change
                return y[name]
            self._y = y
        y = self._y
        if name not in y:
            y.update(zip(("v[1]", "v[2]", "v[3]"), self.core.outputs().v))
        return y[name]

    _STATE_NAMES = ("q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]")

    def _inputs_changed(self, name):
        if not self.initialized:
            self._y = None                        # q0, qd0 or geometry changed

    def _advance(self, t, h):
        self.core.step(self.vector("tau"), h)
        self._y = None

    def _internal_state(self):
        return {"x": list(self.core.x) if self.core is not None else None}

    def _restore_internal(self, state):
        self._y = None
        if state["x"] is None:
            self.core = None
            return
        if self.core is None:
            self.core = self._make_core()
        self.core.x = tuple(state["x"])
