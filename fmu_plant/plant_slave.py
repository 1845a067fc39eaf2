"""What the plant FMUs share: the FMI variables of the arm and their map to
:class:`fmu_plant.plant.ArmPlantCore` (no equation is written here).

The FMU scripts (``arm_plant_slave.py``, ``pinocchio_plant_slave.py``) subclass
:class:`PlantSlave`; they differ only in whose dynamics the core integrates.
"""
from fmu_common.slave import SlaveBase, Var, vec
from fmu_plant.fmi_params import _D, ARM_PARAMETERS, arm_defaults, arm_params_from
from fmu_plant.plant import ArmPlantCore


class PlantSlave(SlaveBase):
    """The 3-joint arm of the paper's Section 4: torques in, joint and tip motion out."""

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

    def _dynamics(self, params):
        """The forward dynamics the core integrates (None: :class:`fmu_plant.arm.ArmModel`)."""
        return None

    def _tip(self, core):
        """Tip position and velocity of the core's state."""
        out = core.outputs()
        return out.p, out.v

    def _make_core(self) -> ArmPlantCore:
        params = arm_params_from(self.values)
        return ArmPlantCore(params, q0=self.vector("q0"), qd0=self.vector("qd0"),
                            substeps=self.values["substeps"], dynamics=self._dynamics(params))

    def _build(self):
        self.core = self._make_core()
        self._y = None

    def _all_outputs(self):
        if self._y is None:                       # the outputs of the current state, once
            core = self.core if self.core is not None else self._make_core()
            y = dict(zip(self._STATE_NAMES, core.x))
            p, v = self._tip(core)
            y.update(zip(("p[1]", "p[2]", "p[3]"), p))
            y.update(zip(("v[1]", "v[2]", "v[3]"), v))
            if self.core is None:                 # parameters may still change
                return y
            self._y = y
        return self._y

    def _output(self, name):
        return self._all_outputs()[name]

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
