"""The controller FMUs: their variables, the lazy, zero-delay evaluation of a controller core
they share, and the map of their parameters to the cores' configs (no equation is written here).

:class:`TaskSpaceSlave` and :class:`JointPidSlave` are complete; :func:`described_controller` gives the
TaskSpaceSlave of an arm described as data (``fmu_plant/arms/<arm>.toml``). The FMU scripts only name them
(pythonfmu 0.7 executes a script again at every instantiation and keeps what its class body
creates, see ``docs/reliability.md``).

Imports :mod:`fmu_common`, the controllers' modules and :mod:`fmu_plant` (the nominal models, the start pose).
"""
import functools
import math
from operator import attrgetter, itemgetter

from fmu_common.slave import Fmi2Status, SlaveBase, Var, finite_numbers, vec
from fmu_controller.controller import TaskSpaceControllerCore
from fmu_controller.joint_controller import JointControllerCore
from fmu_controller.parameters import (CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, JOINT_GAINS,
                                       described_controller_table, joint_gain_values, joint_gains_from)
from fmu_plant.chain import ChainModel, load_description
from fmu_plant.arm import ArmParams
from fmu_plant.plant_slave import ARM_PLANT, start_pose

# the paper's arm: the sizes of its model (n joints, m task axes)
_N, _M = ARM_PLANT.n, ARM_PLANT.m
INPUT_VARIABLES = [
    *vec("q", "input", "rad", "measured joint angle", size=_N),
    *vec("qd", "input", "rad/s", "measured joint velocity", size=_N),
    *vec("p_ref", "input", "m", "reference tip position", size=_M),
    *vec("v_ref", "input", "m/s", "reference tip velocity", size=_M),
    *vec("a_ref", "input", "m/s2", "reference tip acceleration", size=_M),
]
INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")
# e = p(q) - p_ref with the nominal kinematics: only q, p_ref and the nominal geometry
E_DEPENDENCIES = ("q", "p_ref")
E_PARAMETERS = ("nominal.h0", "nominal.l2", "nominal.l3")
# the first law evaluated in step mode warns when the tip starts this far from the reference (m)
START_TOLERANCE = 1e-3


class ControllerSlave(SlaveBase):
    """Outputs are the control law at the current inputs and state, computed when first read, and kept
    until an input or the state changes (a ``doStep`` whose ``advance`` leaves the core's state as it
    was keeps them: a Jacobi master then reads them without a second evaluation)."""

    OUTPUT_DEPENDENCIES = {"tau": INPUTS, "e": E_DEPENDENCIES}
    INITIAL_DEPENDENCIES = {"e": E_PARAMETERS}
    INPUTS = INPUTS
    OUTPUTS = ()               # the core output's three fields that are FMU outputs (name[1..3]), in order
    CORE = None

    def __init__(self, **kwargs):
        self._out = None           # the core's output at the current inputs and state, or None
        self._y = None             # the same, as the FMU's output values (SlaveBase._all_outputs)
        self._inputs = _input_getters(type(self))
        self._start_checked = False
        super().__init__(**kwargs)

    def default_value(self, var):
        name = var.name
        base, _, idx = name.partition("[")
        if base in self.INPUTS:
            # a regular pose: the plant's default start, at rest, the reference at its tip
            start = start_pose()
            return {"q": start.q, "p_ref": start.p}.get(base, (0.0, 0.0, 0.0))[int(idx[0]) - 1]
        return self._start_values()[name]

    def _start_values(self) -> dict:  # pragma: no cover - subclasses override
        raise NotImplementedError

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
            q, qd, p_ref, v_ref, a_ref = self._inputs
            self._out = core.output(q(values), qd(values), p_ref(values), v_ref(values), a_ref(values))
            if self.steps == 0 and self.core is not None and not self._start_checked:
                self._start_checked = True
                self._check_start(self._out.e)
        return self._out

    def _check_start(self, e) -> None:
        """Log a warning (the run goes on) when the tip is not on the reference at the start time."""
        distance = sum(x * x for x in e) ** 0.5
        if distance > START_TOLERANCE:
            self.error(f"the tip starts {distance:.3g} m from the reference p_ref (e = p - p_ref = "
                       f"[{', '.join(f'{x:.4g}' for x in e)}] m at t = {self.time:g} s): the plant's q0 does "
                       f"not put the tip on the trajectory's start; build the system from the scenario "
                       f"(arm_app.systems.scenario_system) or set plant.q0", Fmi2Status.warning)

    def _all_outputs(self):
        if self._y is None:
            self._y = self._output_values(self._compute())
        return self._y

    def _output_values(self, out) -> tuple:
        """The FMU's outputs of the core's output ``out``: the fields :attr:`OUTPUTS`, flattened."""
        a, b, c = _output_fields(type(self))(out)
        return (*a, *b, *c)

    def _advance(self, t, h):
        # the step's command is the law at the inputs set and the state reached (the outputs at doStep): the
        # estimator closes its sample with it, whether or when the master read it (FMI: the outputs after
        # doStep are a function of the inputs set and the steps taken, never of fmi2GetReal calls)
        self._compute()
        if self.core.advance(h):  # the state changed: so may the outputs at the same inputs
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


TASK_SPACE_VARIABLES = [
    *CONTROLLER_TABLE.variables(),
    *INPUT_VARIABLES,
    *vec("tau", "output", "N.m", "commanded joint torque (before saturation)", size=_N),
    *vec("e", "output", "m", "task position error p - p_ref", size=_M),
    *vec("u", "output", "m/s2", "commanded task acceleration", size=_M),
    Var("m_load_hat", "output", "kg", "payload estimate used in tau (0 without payload_estimation)"),
    *vec("load_com_hat", "output", "m", "payload centre of mass estimate in link 3's tip frame (0 without "
         "estimate_com)", size=len(ArmParams().load_com)),
    Var("torque_limited", "output", None, "with limit_scaling: the commanded task acceleration is scaled back to "
        "the torque limits", bool),
]
_TASK_SPACE_START = CONTROLLER_TABLE.values()

# PID gains act on joint errors (torque per angle); computed-torque gains on accelerations
JOINT_PID_VARIABLES = [
    *JOINT_CONTROLLER_TABLE.variables()[:5],       # law, elbow, omega, zeta, m_load_max
    *JOINT_GAINS,
    *JOINT_CONTROLLER_TABLE.variables()[5:],
    *INPUT_VARIABLES,
    *vec("tau", "output", "N.m", "commanded joint torque (before saturation)", size=_N),
    *vec("e", "output", "m", "task position error p - p_ref", size=_M),
    *vec("q_ref", "output", "rad", "joint reference from inverse kinematics", size=_N),
]
_JOINT_START = {**JOINT_CONTROLLER_TABLE.values(), **joint_gain_values(JOINT_CONTROLLER_TABLE.config_type())}


@functools.cache
def _input_getters(cls) -> tuple:
    """One ``itemgetter("x[1]", .., "x[k]")`` per input vector of INPUTS (its entries as the class's VARIABLES
    declare them: ``n`` joints, ``m`` task axes), built once per slave class."""
    names = [v.name for v in cls.VARIABLES if v.causality == "input"]
    return tuple(itemgetter(*(name for name in names if name.partition("[")[0] == base)) for base in cls.INPUTS)


@functools.cache
def _output_fields(cls) -> attrgetter:
    """The attrgetter of the three fields OUTPUTS, built once per slave class."""
    return attrgetter(*cls.OUTPUTS)


class TaskSpaceSlave(ControllerSlave):
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13)."""

    VARIABLES = TASK_SPACE_VARIABLES
    # u = a_ref + g_pos (p - p_ref) + g_vel (v - v_ref) + K_I z: every input, like tau
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "u": INPUTS}
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    _limit_logged = False      # the torque-limit warning was logged (once per run)

    def _start_values(self) -> dict:
        return _TASK_SPACE_START

    def _config(self, values):
        return CONTROLLER_TABLE.config(values)

    def _output_values(self, out) -> tuple:
        return (*super()._output_values(out), out.m_load_hat, *out.com_hat, out.limited)

    def _advance(self, t, h):
        super()._advance(t, h)
        core = self.core
        if core.limit_message is not None and not self._limit_logged:     # said once, with the values
            self._limit_logged = True
            self.error(f"t = {t + h:.6g} s: {core.limit_message}", Fmi2Status.warning)

    def _inputs_changed(self, names):
        super()._inputs_changed(names)
        if names is None and self.core is not None:
            self._limit_logged = self.core.limit_message is not None


class JointPidSlave(ControllerSlave):
    """Joint-space baseline: inverse kinematics of the reference, then PID (no model) or computed torque per joint."""

    VARIABLES = JOINT_PID_VARIABLES
    # q_ref is the IK of p_ref alone
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "q_ref": ("p_ref",)}
    INITIAL_DEPENDENCIES = {**ControllerSlave.INITIAL_DEPENDENCIES,
                            "q_ref": ("elbow", "nominal.h0", "nominal.l2", "nominal.l3")}
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore

    def _start_values(self) -> dict:
        return _JOINT_START

    def _config(self, values):
        return JOINT_CONTROLLER_TABLE.config(values, **joint_gains_from(values))


# ---------------------------------------------------------------------- an arm described as data
def described_controller(arm) -> type:
    """:class:`TaskSpaceSlave` for the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm``
    (the file is read at each call; one class per description and process): the parameters of
    :func:`~fmu_controller.parameters.described_controller_table`, ``q``, ``qd`` of ``n`` and ``p_ref``,
    ``v_ref``, ``a_ref`` of ``m`` in, ``tau`` of ``n``, ``e``, ``u`` of ``m`` and ``torque_limited`` out."""
    return _described(load_description(arm))


@functools.cache
def _described(d) -> type:
    table, n, m, axes = described_controller_table(d), d.n, d.m, d.task
    # the inputs' defaults: a regular pose (the first link horizontal, every further joint bent by 90 degrees; the
    # plant's default start, the chain stretched out, is singular for the law), at rest, the reference at its tip
    q0 = (0.0, *(math.pi / 2,) * (n - 1))
    tip = tuple(float(x) for x in ChainModel(d).tip_position(q0))
    start = {**table.values(), **{f"q[{i}]": v for i, v in enumerate(q0, 1)},
             **{f"p_ref[{i}]": v for i, v in enumerate(tip, 1)}}
    variables = [
        *table.variables(),
        *vec("q", "input", "rad", "measured joint angle", size=n),
        *vec("qd", "input", "rad/s", "measured joint velocity", size=n),
        *vec("p_ref", "input", "m", "reference tip position", size=m, labels=axes),
        *vec("v_ref", "input", "m/s", "reference tip velocity", size=m, labels=axes),
        *vec("a_ref", "input", "m/s2", "reference tip acceleration", size=m, labels=axes),
        *vec("tau", "output", "N.m", "commanded joint torque (before saturation)", size=n),
        *vec("e", "output", "m", "task position error p - p_ref", size=m, labels=axes),
        *vec("u", "output", "m/s2", "commanded task acceleration", size=m, labels=axes),
        Var("torque_limited", "output", None, "with limit_scaling: the commanded task acceleration is scaled back "
            "to the torque limits", bool),
    ]

    def default_value(self, var):
        return start.get(var.name, 0.0)

    def config(self, values):
        return table.config(values).controller

    def output_values(self, out) -> tuple:
        return (*out.tau, *out.e, *out.u, out.limited)

    return type(f"{d.name.capitalize()}ControllerSlave", (TaskSpaceSlave,), {
        "VARIABLES": variables, "__module__": TaskSpaceSlave.__module__,
        "INITIAL_DEPENDENCIES": {"e": ("nominal.length", "nominal.base_height")},
        "default_value": default_value, "_config": config, "_output_values": output_values,
        "_check_internal": _check_internal_sized(m)})


def _check_internal_sized(m: int):
    def check(self, internal):
        # the integral (m) and, with the velocity filter on, its state: as many as the core holds
        size = len(self.core.get_state()) if self.core is not None else len(internal["z"])
        return {"z": finite_numbers("controller state z", internal["z"], max(size, m))}
    return check
