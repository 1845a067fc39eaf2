"""The pythonfmu adapter of the controllers: the lazy, zero-delay evaluation of a controller core they share and
the map of their parameters to the cores' configs (no equation is written here); what they declare is their unit's
(:mod:`fmu_controller.controller_unit`).

:class:`TaskSpaceSlave` is the task-space controller of the paper's 3-joint arm (:data:`ARM_CONTROLLER`);
:func:`described_controller` gives the same class for an arm described as data (``fmu_plant/arms/<arm>.toml``),
its :class:`ControllerUnit` the only difference. :class:`JointPidSlave` is the paper arm's joint-space baseline.
The FMU scripts only name them (pythonfmu 0.7 executes a script again at every instantiation and keeps what its
class body creates, see ``docs/reliability.md``).

Imports :mod:`fmu_common` (:mod:`fmu_common.slave`: pythonfmu), the controllers' modules and :mod:`fmu_plant`
(the plant units' sizes).
"""
from __future__ import annotations

import functools
from operator import attrgetter, itemgetter

from fmu_common.fmu_state import finite_numbers
from fmu_common.slave import Fmi2Status, SlaveBase
from fmu_controller.controller import TaskSpaceControllerCore
from fmu_controller.controller_unit import (ARM_CONTROLLER, INPUTS, JOINT_PID_VARIABLES,
                                            TASK_SPACE_VARIABLES, ControllerUnit, chain_controller_unit,
                                            described_controller_unit, joint_pid_declaration)
from fmu_controller.joint_controller import JointControllerCore
from fmu_controller.parameters import JOINT_CONTROLLER_TABLE, joint_gains_from
from fmu_plant.chain import load_description

__all__ = ["ControllerUnit", "ARM_CONTROLLER", "ControllerSlave", "TaskSpaceSlave", "JointPidSlave",
           "described_controller", "described_controller_unit", "INPUTS", "TASK_SPACE_VARIABLES", "JOINT_PID_VARIABLES"]

# the first law evaluated in step mode warns when the tip starts this far from the reference (m)
START_TOLERANCE = 1e-3


class ControllerSlave(SlaveBase):
    """Outputs are the control law at the current inputs and state, computed when first read, and kept
    until an input or the state changes (a ``doStep`` whose ``advance`` leaves the core's state as it
    was keeps them: a Jacobi master then reads them without a second evaluation). ``UNIT`` sizes it."""

    UNIT: ControllerUnit = ARM_CONTROLLER
    INPUTS = INPUTS
    OUTPUTS = ()               # the core output's three vector fields that are FMU outputs (name[1..k]), in order
    CORE = None

    def __init__(self, **kwargs):
        self._out = None           # the core's output at the current inputs and state, or None
        self._y = None             # the same, as the FMU's output values (SlaveBase._all_outputs)
        self._inputs = _input_getters(type(self))
        self._start_checked = False
        super().__init__(**kwargs)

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

    DECLARATION = ARM_CONTROLLER.declaration()
    OUTPUTS = ("tau", "e", "u")
    CORE = TaskSpaceControllerCore
    _limit_logged = False      # the torque-limit warning was logged (once per run)

    @classmethod
    def of(cls, unit: ControllerUnit) -> type:
        """This slave class for the controller ``unit`` (its declaration: variables, start values and
        dependencies)."""
        return type(f"{unit.name.capitalize()}ControllerSlave", (cls,), {
            "UNIT": unit, "DECLARATION": unit.declaration(), "__module__": cls.__module__})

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

    DECLARATION = joint_pid_declaration()
    OUTPUTS = ("tau", "e", "q_ref")
    CORE = JointControllerCore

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


@functools.cache
def _described(d) -> type:
    return TaskSpaceSlave.of(chain_controller_unit(d))
