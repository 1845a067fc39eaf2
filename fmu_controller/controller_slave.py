"""What the controller FMUs share: inputs, nominal-model variables and the lazy, zero-delay
evaluation of a controller core (no equation is written here).

A subclass (an FMU script) gives ``VARIABLES`` (with :data:`INPUT_VARIABLES` and
:data:`NOMINAL`), ``CORE`` (the core class), ``DEFAULTS`` (its default config),
``default_value`` for its own parameters, and ``_config``.
"""
from fmu_common.slave import SlaveBase, Var, vec
from fmu_plant.fmi_params import ARM_PARAMETERS, arm_defaults

NOMINAL = [Var(f"nominal.{v.name}", v.causality, v.unit, f"nominal model: {v.description}", v.kind)
           for v in ARM_PARAMETERS if not v.name.startswith("tau_max")]

INPUT_VARIABLES = [
    *vec("q", "input", "rad", "measured joint angle"),
    *vec("qd", "input", "rad/s", "measured joint velocity"),
    *vec("p_ref", "input", "m", "reference tip position"),
    *vec("v_ref", "input", "m/s", "reference tip velocity"),
    *vec("a_ref", "input", "m/s2", "reference tip acceleration"),
]

# start values of the inputs: a regular pose (the start of exp2), so that the initial outputs exist
_INPUT_START = {"q": (0.0, 0.78, -2.06), "p_ref": (0.8, 0.0, 0.6)}


class ControllerSlave(SlaveBase):
    """Outputs are the control law at the current inputs and state, computed when first read."""

    OUTPUT_DEPENDS_ON_INPUTS = True
    INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")
    OUTPUTS = ()               # the core output's fields that are FMU outputs (name[1..3])
    CORE = None
    DEFAULTS = None

    def __init__(self, **kwargs):
        self.core = None
        self._out = None           # the core's output at the current inputs and state, or None
        self._y = None             # the same, as {output name: value}
        self._last_valid = {}      # the last value read of each output (returned if the law fails)
        super().__init__(**kwargs)

    def default_value(self, var):
        name = var.name
        if name.startswith("nominal."):
            return arm_defaults(self.DEFAULTS.nominal)[name[len("nominal."):]]
        base, _, idx = name.partition("[")
        if base in self.INPUTS:
            return _INPUT_START.get(base, (0.0, 0.0, 0.0))[int(idx[0]) - 1]
        value = self._parameter_default(base)
        return value[int(idx[0]) - 1] if idx else value

    def _parameter_default(self, base):
        return getattr(self.DEFAULTS, base)

    def _config(self):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _build(self):
        self.core = self.CORE(self._config())
        self._out = self._y = None

    def _inputs_changed(self, name):
        self._out = self._y = None

    def _compute(self):
        if self._out is None:
            core = self.core if self.core is not None else self.CORE(self._config())
            self._out = core.output(*(self.vector(n) for n in self.INPUTS))
        return self._out

    def _all_outputs(self):
        if self._y is None:
            out = self._compute()
            self._y = {f"{base}[{i}]": value for base in self.OUTPUTS
                       for i, value in enumerate(getattr(out, base), start=1)}
            self._last_valid = self._y
        return self._y

    def _output(self, name):
        return self._all_outputs()[name]

    def _fallback_output(self, name):
        return self._last_valid.get(name, 0.0)

    def _advance(self, t, h):
        self._compute()
        self.core.advance(h)
        self._out = self._y = None

    def _internal_state(self):
        return {"z": list(self.core.z) if self.core is not None else None,
                "last_valid": dict(self._last_valid)}

    def _restore_internal(self, state):
        self._last_valid = dict(state["last_valid"])
        self._out = self._y = None
        if state["z"] is None:
            self.core = None
            return
        if self.core is None:
            self.core = self.CORE(self._config())
        self.core.set_state(state["z"])
        self.core.last = None
