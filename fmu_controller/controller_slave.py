"""The controller FMUs: what sizes one (:class:`ControllerUnit`), their variables, the lazy, zero-delay
evaluation of a controller core they share, and the map of their parameters to the cores' configs (no
equation is written here).

:class:`TaskSpaceSlave` is the task-space controller of the paper's 3-joint arm (:data:`ARM_CONTROLLER`);
:func:`described_controller` gives the same class for an arm described as data (``fmu_plant/arms/<arm>.toml``),
its :class:`ControllerUnit` the only difference. :class:`JointPidSlave` is the paper arm's joint-space baseline.
The FMU scripts only name them (pythonfmu 0.7 executes a script again at every instantiation and keeps what its
class body creates, see ``docs/reliability.md``).

Imports :mod:`fmu_common`, the controllers' modules and :mod:`fmu_plant` (the nominal models, the plant units'
sizes, the start pose).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter, itemgetter

from fmu_common.fmu_state import finite_numbers
from fmu_common.params import ParameterTable, Var, vec
from fmu_common.slave import Fmi2Status, SlaveBase
from fmu_controller.controller import TaskSpaceControllerCore
from fmu_controller.joint_controller import JointControllerCore
from fmu_controller.parameters import (CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, JOINT_GAINS,
                                       described_controller_table, joint_gain_values, joint_gains_from)
from fmu_plant.arm import ArmParams
from fmu_plant.chain import load_description
from fmu_plant.plant_slave import ARM_PLANT, PlantUnit, chain_unit, start_pose

__all__ = ["ControllerUnit", "ARM_CONTROLLER", "ControllerSlave", "TaskSpaceSlave", "JointPidSlave",
           "described_controller", "described_controller_unit", "INPUTS", "TASK_SPACE_VARIABLES", "JOINT_PID_VARIABLES"]

INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")
# e = p(q) - p_ref with the nominal kinematics: only q, p_ref and the nominal geometry
E_DEPENDENCIES = ("q", "p_ref")
# the first law evaluated in step mode warns when the tip starts this far from the reference (m)
START_TOLERANCE = 1e-3
_LIMITED = Var("torque_limited", "output", None, "with limit_scaling: the commanded task acceleration is scaled "
               "back to the torque limits", bool)


@dataclass(frozen=True)
class ControllerUnit:
    """What one arm's task-space controller FMU is made of, sized by the arm's model (its plant unit's ``n``
    joints and task coordinates ``task``).

    Attributes
    ----------
    name : str
        The arm's name.
    table : ParameterTable
        The parameters; the nominal model's under ``nominal.``.
    plant : PlantUnit
        The arm's plant: ``q``, ``qd``, ``tau`` have its ``n`` entries, ``p_ref``, ``v_ref``, ``a_ref``, ``e``,
        ``u`` its ``m``; ``e``'s initial dependencies are its geometry under ``nominal.``.
    pose : callable
        ``() -> (q, p)``: the inputs' default, a regular pose at rest with the reference at its tip ``p``.
    controller : callable
        The core's :class:`~fmu_controller.controller.ControllerConfig` of the table's configuration.
    labels : bool
        The task vectors' descriptions end in the axis (`` (x)``), else in the index (`` (1)``).
    estimates : tuple of Var
        The payload estimator's outputs, between ``u`` and ``torque_limited`` (none: the arm has no estimator);
        their values are the core output's ``m_load_hat`` and ``com_hat``.
    """

    name: str
    table: ParameterTable
    plant: PlantUnit
    pose: Callable
    controller: Callable
    labels: bool = False
    estimates: tuple = ()

    @property
    def n(self) -> int:
        return self.plant.n

    @property
    def m(self) -> int:
        return self.plant.m

    @property
    def geometry(self) -> tuple:
        """The nominal parameters the tip's position, so ``e``, depends on."""
        return tuple(f"nominal.{g}" for g in self.plant.geometry)

    @property
    def axes(self) -> tuple | None:
        """The words of the task vectors' descriptions (None: the indices)."""
        return self.plant.task if self.labels else None

    @functools.cached_property
    def inputs(self) -> list[Var]:
        """``q[1..n]``, ``qd[1..n]``, ``p_ref[1..m]``, ``v_ref[1..m]``, ``a_ref[1..m]``."""
        n, m, axes = self.n, self.m, self.axes
        return [
            *vec("q", "input", "rad", "measured joint angle", size=n),
            *vec("qd", "input", "rad/s", "measured joint velocity", size=n),
            *vec("p_ref", "input", "m", "reference tip position", size=m, labels=axes),
            *vec("v_ref", "input", "m/s", "reference tip velocity", size=m, labels=axes),
            *vec("a_ref", "input", "m/s2", "reference tip acceleration", size=m, labels=axes),
        ]

    @functools.cached_property
    def variables(self) -> list[Var]:
        """The task-space controller FMU's variables: the parameters, :attr:`inputs`, then ``tau[1..n]``,
        ``e[1..m]``, ``u[1..m]``, :attr:`estimates` and ``torque_limited``."""
        n, m, axes = self.n, self.m, self.axes
        return [
            *self.table.variables(),
            *self.inputs,
            *vec("tau", "output", "N.m", "commanded joint torque (before saturation)", size=n),
            *vec("e", "output", "m", "task position error p - p_ref", size=m, labels=axes),
            *vec("u", "output", "m/s2", "commanded task acceleration", size=m, labels=axes),
            *self.estimates,
            _LIMITED,
        ]

    @functools.cached_property
    def input_start(self) -> dict:
        """The inputs' start values that are not 0: ``q`` and ``p_ref`` of :attr:`pose`."""
        q, p = self.pose()
        return {**{f"q[{i}]": v for i, v in enumerate(q, 1)}, **{f"p_ref[{i}]": v for i, v in enumerate(p, 1)}}

    @functools.cached_property
    def start(self) -> dict:
        """The start values that are not 0: the parameters' (the table's defaults) and :attr:`input_start`."""
        return {**self.table.values(), **self.input_start}

    @property
    def initial_dependencies(self) -> dict:
        return {"e": self.geometry}


def _paper_pose() -> tuple:
    start = start_pose()           # the plant's default start, at rest, the reference at its tip
    return start.q, start.p


# the paper's arm: the plant's sizes (fmu_plant.plant_slave.ARM_PLANT), the payload estimator's outputs
ARM_CONTROLLER = ControllerUnit("arm", CONTROLLER_TABLE, ARM_PLANT, _paper_pose, lambda cfg: cfg, estimates=(
    Var("m_load_hat", "output", "kg", "payload estimate used in tau (0 without payload_estimation)"),
    *vec("load_com_hat", "output", "m", "payload centre of mass estimate in link 3's tip frame (0 without "
         "estimate_com)", size=len(ArmParams().load_com))))


class ControllerSlave(SlaveBase):
    """Outputs are the control law at the current inputs and state, computed when first read, and kept
    until an input or the state changes (a ``doStep`` whose ``advance`` leaves the core's state as it
    was keeps them: a Jacobi master then reads them without a second evaluation). ``UNIT`` sizes it."""

    UNIT: ControllerUnit = ARM_CONTROLLER
    OUTPUT_DEPENDENCIES = {"tau": INPUTS, "e": E_DEPENDENCIES}
    INPUTS = INPUTS
    OUTPUTS = ()               # the core output's three vector fields that are FMU outputs (name[1..k]), in order
    CORE = None

    def __init__(self, **kwargs):
        self._out = None           # the core's output at the current inputs and state, or None
        self._y = None             # the same, as the FMU's output values (SlaveBase._all_outputs)
        self._inputs = _input_getters(type(self))
        self._start_checked = False
        super().__init__(**kwargs)

    def default_value(self, var):
        # the parameters' defaults; the inputs a regular pose at rest, the reference at its tip (ControllerUnit.pose)
        return self._start_values().get(var.name, 0.0)

    def _start_values(self) -> dict:  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _config(self, values):  # pragma: no cover - subclasses override
        raise NotImplementedError

    def _integrals(self) -> int:
        """The integrators the core's state starts with (its integral action's entries)."""
        return self.UNIT.m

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
        # the core's whole state: the integral and, with estimation or the velocity filter on, their states
        return {"z": list(self.core.get_state())}

    def _check_internal(self, internal):
        # the integral and, with estimation or the velocity filter on, their states: as many as the core holds
        size = len(self.core.get_state()) if self.core is not None else len(internal["z"])
        return {"z": finite_numbers("controller state z", internal["z"], max(size, self._integrals()))}

    def _restore_internal(self, core, internal):
        core.set_state(internal["z"])
        core.last = None


TASK_SPACE_VARIABLES = ARM_CONTROLLER.variables

# PID gains act on joint errors (torque per angle); computed-torque gains on accelerations
JOINT_PID_VARIABLES = [
    *JOINT_CONTROLLER_TABLE.variables()[:5],       # law, elbow, omega, zeta, m_load_max
    *JOINT_GAINS,
    *JOINT_CONTROLLER_TABLE.variables()[5:],
    *ARM_CONTROLLER.inputs,
    *vec("tau", "output", "N.m", "commanded joint torque (before saturation)", size=ARM_CONTROLLER.n),
    *vec("e", "output", "m", "task position error p - p_ref", size=ARM_CONTROLLER.m),
    *vec("q_ref", "output", "rad", "joint reference from inverse kinematics", size=ARM_CONTROLLER.n),
]


@functools.cache
def _joint_start() -> dict:
    return {**JOINT_CONTROLLER_TABLE.values(), **joint_gain_values(JOINT_CONTROLLER_TABLE.config_type()),
            **ARM_CONTROLLER.input_start}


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
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13), of the paper's arm
    (another arm: :meth:`of`, :func:`described_controller`)."""

    VARIABLES = ARM_CONTROLLER.variables
    INITIAL_DEPENDENCIES = ARM_CONTROLLER.initial_dependencies
    # u = a_ref + g_pos (p - p_ref) + g_vel (v - v_ref) + K_I z: every input, like tau
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "u": INPUTS}
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    _limit_logged = False      # the torque-limit warning was logged (once per run)

    @classmethod
    def of(cls, unit: ControllerUnit) -> type:
        """This slave class for the controller ``unit`` (its variables, start values and dependencies)."""
        return type(f"{unit.name.capitalize()}ControllerSlave", (cls,), {
            "UNIT": unit, "VARIABLES": unit.variables, "INITIAL_DEPENDENCIES": unit.initial_dependencies,
            "__module__": cls.__module__})

    def _start_values(self) -> dict:
        return self.UNIT.start

    def _config(self, values):
        return self.UNIT.controller(self.UNIT.table.config(values))

    def _output_values(self, out) -> tuple:
        estimates = (out.m_load_hat, *out.com_hat) if self.UNIT.estimates else ()
        return (*super()._output_values(out), *estimates, out.limited)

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
    """Joint-space baseline of the paper's arm: inverse kinematics of the reference, then PID (no model) or
    computed torque per joint."""

    VARIABLES = JOINT_PID_VARIABLES
    # q_ref is the IK of p_ref alone
    OUTPUT_DEPENDENCIES = {**ControllerSlave.OUTPUT_DEPENDENCIES, "q_ref": ("p_ref",)}
    INITIAL_DEPENDENCIES = {**ARM_CONTROLLER.initial_dependencies, "q_ref": ("elbow", *ARM_CONTROLLER.geometry)}
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore

    def _start_values(self) -> dict:
        return _joint_start()

    def _config(self, values):
        return JOINT_CONTROLLER_TABLE.config(values, **joint_gains_from(values))

    def _integrals(self) -> int:
        return self.UNIT.n                   # per joint


# ---------------------------------------------------------------------- an arm described as data
def described_controller(arm) -> type:
    """:class:`TaskSpaceSlave` for the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm``
    (the file is read at each call; one class per description and process): the parameters of
    :func:`~fmu_controller.parameters.described_controller_table`, ``q``, ``qd`` of ``n`` and ``p_ref``,
    ``v_ref``, ``a_ref`` of ``m`` in, ``tau`` of ``n``, ``e``, ``u`` of ``m`` and ``torque_limited`` out."""
    return _described(load_description(arm))


def described_controller_unit(arm) -> ControllerUnit:
    """The controller unit of the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm``."""
    return _unit(load_description(arm))


@functools.cache
def _unit(d) -> ControllerUnit:
    def pose() -> tuple:
        # a regular pose (the first link horizontal, every further joint bent by 90 degrees; the plant's default
        # start, the chain stretched out, is singular for the law), at rest, the reference at its tip
        q0 = (0.0, *(math.pi / 2,) * (d.n - 1))
        return q0, tuple(float(x) for x in d.model().tip_position(q0))

    return ControllerUnit(d.name, described_controller_table(d), chain_unit(d), pose,
                          lambda cfg: cfg.controller, labels=True)


@functools.cache
def _described(d) -> type:
    return TaskSpaceSlave.of(_unit(d))
