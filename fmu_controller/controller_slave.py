"""The controller FMUs: their variables, the lazy, zero-delay evaluation of a controller core
they share, and the map of their parameters to the cores' configs (no equation is written here).

:class:`TaskSpaceSlave` and :class:`JointPidSlave` are complete; the FMU scripts only name them
(pythonfmu 0.7 executes a script again at every instantiation and keeps what its class body
creates, see ``docs/reliability.md``).
"""
import functools
from itertools import chain
from operator import attrgetter, itemgetter

from fmu_common.slave import SlaveBase, Var, finite_numbers, vec
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.joint_controller import LAWS, JointControllerConfig, JointControllerCore
from fmu_plant.arm import InvalidParameterError
from fmu_plant.fmi_params import ARM_PARAMETERS, arm_defaults, arm_params_from
from fmu_plant.plant_slave import start_pose

NOMINAL = [Var(f"nominal.{v.name}", v.causality, v.unit, f"nominal model: {v.description}", v.kind,
               min=v.min, max=v.max)
           for v in ARM_PARAMETERS if not v.name.startswith("tau_max")]

INPUT_VARIABLES = [
    *vec("q", "input", "rad", "measured joint angle"),
    *vec("qd", "input", "rad/s", "measured joint velocity"),
    *vec("p_ref", "input", "m", "reference tip position"),
    *vec("v_ref", "input", "m/s", "reference tip velocity"),
    *vec("a_ref", "input", "m/s2", "reference tip acceleration"),
]
INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")
# e = p(q) - p_ref with the nominal kinematics: only q, p_ref and the nominal geometry
E_DEPENDENCIES = ("q", "p_ref")
E_PARAMETERS = ("nominal.h0", "nominal.l2", "nominal.l3")


class ControllerSlave(SlaveBase):
    """Outputs are the control law at the current inputs and state, computed when first read."""

    OUTPUT_DEPENDENCIES = {"tau": INPUTS, "e": E_DEPENDENCIES}
    INITIAL_DEPENDENCIES = {"e": E_PARAMETERS}
    INPUTS = INPUTS
    OUTPUTS = ()               # the core output's fields that are FMU outputs (name[1..3])
    CORE = None
    DEFAULTS = None

    def __init__(self, **kwargs):
        self._out = None           # the core's output at the current inputs and state, or None
        self._y = None             # the same, as {output name: value}
        super().__init__(**kwargs)

    def default_value(self, var):
        name = var.name
        if name.startswith("nominal."):
            return arm_defaults(self.DEFAULTS.nominal)[name[len("nominal."):]]
        base, _, idx = name.partition("[")
        if base in self.INPUTS:
            # a regular pose: the plant's default start, at rest, the reference at its tip
            start = start_pose()
            return {"q": start.q, "p_ref": start.p}.get(base, (0.0, 0.0, 0.0))[int(idx[0]) - 1]
        value = self._parameter_default(base)
        return value[int(idx[0]) - 1] if idx else value

    def _parameter_default(self, base):
        return getattr(self.DEFAULTS, base)

    def _config(self, values):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _build_core(self, values):
        return self.CORE(self._config(values))

    def _inputs_changed(self, names):
        self._out = self._y = None

    def _compute(self):
        if self._out is None:
            core = self.core if self.core is not None else self._build_core(self.values)
            values = self.values
            self._out = core.output(*[get(values) for get in _input_getters(type(self))])
        return self._out

    def _all_outputs(self):
        if self._y is None:
            fields, names = _output_layout(type(self))
            self._y = dict(zip(names, chain.from_iterable(fields(self._compute()))))
        return self._y

    def _advance(self, t, h):
        self._compute()
        self.core.advance(h)
        self._out = self._y = None

    def _internal_state(self):
        # the core's whole state: the integral and, with estimation on, the estimator's
        return {"z": list(self.core.get_state())}

    def _check_internal(self, internal):
        # the integral (3) and, with estimation on, the estimator's state: as many as the core holds
        size = len(self.core.get_state()) if self.core is not None else len(internal["z"])
        return {"z": finite_numbers("controller state z", internal["z"], max(size, 3))}

    def _restore_internal(self, core, internal):
        core.set_state(internal["z"])
        core.last = None


_SINGULAR_TOL = Var("singular_tol", "parameter", "1", "reject poses with r/(l2+l3) or |sin q3| below this",
                    min=0.0, max=1.0)
_TAU_MAX = vec("tau_max", "parameter", "N.m", "torque limit assumed for anti-windup, joint", min=0.0)
_ANTI_WINDUP = Var("anti_windup", "parameter", None, "hold the integrators while a torque exceeds tau_max", bool)

# the variable tables live here, not in the FMU scripts: pythonfmu 0.7 executes a script again at
# every instantiation and keeps what its class body creates (docs/reliability.md)
TASK_SPACE_VARIABLES = [
    *vec("dx_max", "parameter", "m", "maximum acceptable position deviation (Bryson weight)", min=0.0),
    *vec("dv_max", "parameter", "m/s", "maximum acceptable velocity deviation, INF for none", allow_inf=True,
         min=0.0),
    *vec("u_max", "parameter", "m/s2", "maximum acceptable feedback acceleration", min=0.0),
    Var("zeta_min", "parameter", "1", "minimum relative damping per axis (0: as designed, 1: no overshoot)",
        min=0.0),
    *vec("integral", "parameter", None, "integral action on axis", bool),
    *vec("K_I", "parameter", "1/s3", "integral gain on axis, < 0; 0 takes the rule g^2/(5 g_vel)", max=0.0),
    Var("feedforward", "parameter", None, "acceleration feedforward (eq. 13)", bool),
    *_TAU_MAX, _ANTI_WINDUP, _SINGULAR_TOL,
    Var("payload_estimation", "parameter", None, "estimate the payload mass at the tip online and add it "
        "to the model of eq. (7)", bool),
    Var("estimator_bandwidth", "parameter", "rad/s", "payload estimator bandwidth lambda_m, >= 0; "
        "0 takes the rule sqrt(-g_pos) of the slowest axis", min=0.0),
    Var("regressor_bandwidth", "parameter", "rad/s", "bandwidth of the estimator's regressor filter, >= 0; "
        "0 takes 5 lambda_m", min=0.0),
    Var("m_load_hat0", "parameter", "kg", "initial payload estimate, in [m_load_hat_min, m_load_hat_max]",
        min=0.0),
    Var("m_load_hat_min", "parameter", "kg", "lower bound of the payload estimate, >= 0", min=0.0),
    Var("m_load_hat_max", "parameter", "kg", "upper bound of the payload estimate, >= m_load_hat0", min=0.0),
    *NOMINAL,
    *INPUT_VARIABLES,
    *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
    *vec("e", "output", "m", "task position error p - p_ref"),
    *vec("u", "output", "m/s2", "commanded task acceleration"),
    Var("m_load_hat", "output", "kg", "payload estimate used in tau (0 without payload_estimation)"),
]

# PID gains act on joint errors (torque per angle); computed-torque gains on accelerations
JOINT_PID_VARIABLES = [
    Var("law", "parameter", None, "control law: 'pid' (no model) or 'computed-torque' (nominal model)", str),
    Var("elbow", "parameter", None, "inverse-kinematics branch: 'up' (q3 < 0) or 'down' (q3 > 0)", str),
    Var("omega", "parameter", "1/s", "design bandwidth per joint", min=0.0),
    Var("zeta", "parameter", "1", "design relative damping per joint", min=0.0),
    Var("m_load_max", "parameter", "kg", "largest payload assumed when tuning the PID for the worst case", min=0.0),
    *vec("kp", "parameter", "N.m/rad", "PID proportional gain of joint, 0: tuned (law 'pid')", min=0.0),
    *vec("kd", "parameter", "N.m.s/rad", "PID derivative gain of joint, 0: tuned (law 'pid')", min=0.0),
    *vec("ki", "parameter", "N.m/(rad.s)", "PID integral gain of joint, 0: tuned (law 'pid')", min=0.0),
    *vec("ct.kp", "parameter", "1/s2", "computed-torque proportional gain of joint, 0: tuned", min=0.0),
    *vec("ct.kd", "parameter", "1/s", "computed-torque derivative gain of joint, 0: tuned", min=0.0),
    *vec("ct.ki", "parameter", "1/s3", "computed-torque integral gain of joint, 0: tuned", min=0.0),
    *vec("integral", "parameter", None, "integral action on joint", bool),
    Var("feedforward", "parameter", None, "joint acceleration feedforward (computed torque)", bool),
    *_TAU_MAX, _ANTI_WINDUP, _SINGULAR_TOL,
    *NOMINAL,
    *INPUT_VARIABLES,
    *vec("tau", "output", "N.m", "commanded joint torque (before saturation)"),
    *vec("e", "output", "m", "task position error p - p_ref"),
    *vec("q_ref", "output", "rad", "joint reference from inverse kinematics"),
]


@functools.cache
def _input_getters(cls) -> tuple:
    """One ``itemgetter("x[1]", "x[2]", "x[3]")`` per input vector of INPUTS, built once per slave class."""
    return tuple(itemgetter(*(f"{base}[{i}]" for i in (1, 2, 3))) for base in cls.INPUTS)


@functools.cache
def _output_layout(cls) -> tuple:
    """``(attrgetter of the fields OUTPUTS, their FMU output names name[1..3] in the same order)``,
    built once per slave class."""
    names = tuple(f"{base}[{i}]" for base in cls.OUTPUTS for i in (1, 2, 3))
    return attrgetter(*cls.OUTPUTS), names


def _vector(values, name):
    return tuple(values[f"{name}[{i}]"] for i in (1, 2, 3))


class TaskSpaceSlave(ControllerSlave):
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13)."""

    VARIABLES = TASK_SPACE_VARIABLES
    # u = a_ref + g_pos (p - p_ref) + g_vel (v - v_ref) + K_I z: every input, like tau
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "u": INPUTS}
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    DEFAULTS = ControllerConfig()

    def _parameter_default(self, base):
        return (0.0, 0.0, 0.0) if base == "K_I" else getattr(self.DEFAULTS, base)

    def _config(self, values) -> ControllerConfig:
        v = lambda n: _vector(values, n)  # noqa: E731
        return ControllerConfig(
            dx_max=v("dx_max"), dv_max=v("dv_max"), u_max=v("u_max"), zeta_min=values["zeta_min"],
            integral=v("integral"), K_I=tuple(None if x == 0.0 else x for x in v("K_I")),
            feedforward=values["feedforward"], tau_max=v("tau_max"), anti_windup=values["anti_windup"],
            singular_tol=values["singular_tol"],
            nominal=arm_params_from(values, prefix="nominal.", tau_max=v("tau_max")),
            payload_estimation=values["payload_estimation"], estimator_bandwidth=values["estimator_bandwidth"],
            regressor_bandwidth=values["regressor_bandwidth"], m_load_hat0=values["m_load_hat0"],
            m_load_hat_min=values["m_load_hat_min"], m_load_hat_max=values["m_load_hat_max"])

    def _all_outputs(self):
        if self._y is None:
            y = super()._all_outputs()
            y["m_load_hat"] = self._out.m_load_hat
        return self._y


class JointPidSlave(ControllerSlave):
    """Joint-space baseline: inverse kinematics of the reference, then PID (no model) or computed torque per joint."""

    VARIABLES = JOINT_PID_VARIABLES
    # q_ref is the IK of p_ref alone
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "q_ref": ("p_ref",)}
    INITIAL_DEPENDENCIES = {**ControllerSlave.INITIAL_DEPENDENCIES,
                            "q_ref": ("elbow", "nominal.h0", "nominal.l2", "nominal.l3")}
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore
    DEFAULTS = JointControllerConfig()
    GAINS = ("kp", "kd", "ki")

    def _parameter_default(self, base):
        if base.removeprefix("ct.") in self.GAINS:
            return (0.0, 0.0, 0.0)
        return getattr(self.DEFAULTS, base)

    def _config(self, values) -> JointControllerConfig:
        v = lambda n: _vector(values, n)  # noqa: E731
        law = values["law"]
        used, unused = ("", "ct.") if law == "pid" else ("ct.", "")
        for g in self.GAINS:                    # a gain of the other law would have no effect
            for i, x in enumerate(v(unused + g), start=1):
                if x != 0.0 and law in LAWS:
                    raise InvalidParameterError(f"{unused}{g}[{i}] = {x!r} has no effect with law = {law!r} "
                                                f"(it uses {used}{g})")
        gains = {g: tuple(None if x == 0.0 else x for x in v(used + g)) for g in self.GAINS}
        return JointControllerConfig(
            law=law, elbow=values["elbow"], omega=values["omega"], zeta=values["zeta"],
            m_load_max=values["m_load_max"], **gains, integral=v("integral"), feedforward=values["feedforward"],
            tau_max=v("tau_max"), anti_windup=values["anti_windup"], singular_tol=values["singular_tol"],
            nominal=arm_params_from(values, prefix="nominal.", tau_max=v("tau_max")))
