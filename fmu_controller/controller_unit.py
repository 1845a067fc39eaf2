"""What sizes a controller FMU and what it declares, whatever its FMI kind: :class:`ControllerUnit` (the
task-space controller of an arm, sized by its plant unit) and its :meth:`ControllerUnit.declaration`;
:data:`ARM_CONTROLLER`, the paper's 3-joint arm's; :func:`joint_pid_declaration`, the paper arm's joint-space
baseline; :func:`described_controller_unit`, an arm described as data (``fmu_plant/arms/<arm>.toml``).

Imports :mod:`fmu_common` (no FMI adapter), the controllers' parameter tables and :mod:`fmu_plant` (the plant
units' sizes, the start pose).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

from fmu_common.model_description import UnitDeclaration
from fmu_common.params import ParameterTable, Var, vec
from fmu_controller.parameters import (CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, JOINT_GAINS,
                                       described_controller_table, joint_gain_values)
from fmu_plant.arm import ArmParams
from fmu_plant.chain import load_description
from fmu_plant.plant_unit import ARM_PLANT, PlantUnit, chain_unit, start_pose

__all__ = ["ControllerUnit", "ARM_CONTROLLER", "INPUTS", "E_DEPENDENCIES", "TASK_SPACE_DEPENDENCIES",
           "JOINT_PID_DEPENDENCIES", "TASK_SPACE_VARIABLES", "JOINT_PID_VARIABLES", "joint_pid_declaration",
           "described_controller_unit", "chain_controller_unit", "described_declaration"]

INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")
# e = p(q) - p_ref with the nominal kinematics: only q, p_ref and the nominal geometry
E_DEPENDENCIES = ("q", "p_ref")
# what the outputs depend on: tau and u = a_ref + g_pos (p - p_ref) + g_vel (v - v_ref) + K_I z every input, e
# only q and p_ref; the joint controller's q_ref (the IK of p_ref) on p_ref alone
TASK_SPACE_DEPENDENCIES = {"tau": INPUTS, "e": E_DEPENDENCIES, "u": INPUTS}
JOINT_PID_DEPENDENCIES = {"tau": INPUTS, "e": E_DEPENDENCIES, "q_ref": ("p_ref",)}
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
    description : str or None
        The FMU's description (None: none).
    """

    name: str
    table: ParameterTable
    plant: PlantUnit
    pose: Callable
    controller: Callable
    labels: bool = False
    estimates: tuple = ()
    description: str | None = None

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

    @functools.cached_property
    def _declaration(self) -> UnitDeclaration:
        start = self.start
        return UnitDeclaration(self.variables, {v.name: start.get(v.name, 0.0) for v in self.variables
                                                if v.causality != "output"},
                               output_dependencies=TASK_SPACE_DEPENDENCIES,
                               initial_dependencies=self.initial_dependencies, description=self.description)

    def declaration(self) -> UnitDeclaration:
        """What the task-space controller FMU declares: :attr:`variables`, their start values (:attr:`start`, else
        0), the outputs' dependencies (:data:`TASK_SPACE_DEPENDENCIES`) and ``e``'s initial ones (:attr:`geometry`)."""
        return self._declaration


def _paper_pose() -> tuple:
    start = start_pose()           # the plant's default start, at rest, the reference at its tip
    return start.q, start.p


# the paper's arm: the plant's sizes (fmu_plant.plant_unit.ARM_PLANT), the payload estimator's outputs
ARM_CONTROLLER = ControllerUnit("arm", CONTROLLER_TABLE, ARM_PLANT, _paper_pose, lambda cfg: cfg, estimates=(
    Var("m_load_hat", "output", "kg", "payload estimate used in tau (0 without payload_estimation)"),
    *vec("load_com_hat", "output", "m", "payload centre of mass estimate in link 3's tip frame (0 without "
         "estimate_com)", size=len(ArmParams().load_com))),
    description="Task-space controller: non-linear compensation plus LQR-PI per axis x, y, z")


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
def joint_pid_declaration() -> UnitDeclaration:
    """What the paper arm's joint-space controller FMU declares: :data:`JOINT_PID_VARIABLES`, their start values
    (the table's defaults and gains, the paper controller's inputs', else 0), the outputs' dependencies
    (:data:`JOINT_PID_DEPENDENCIES`) and their initial ones (``e`` and ``q_ref`` on the nominal geometry)."""
    start = {**JOINT_CONTROLLER_TABLE.values(), **joint_gain_values(JOINT_CONTROLLER_TABLE.config_type()),
             **ARM_CONTROLLER.input_start}
    return UnitDeclaration(
        JOINT_PID_VARIABLES, {v.name: start.get(v.name, 0.0) for v in JOINT_PID_VARIABLES if v.causality != "output"},
        output_dependencies=JOINT_PID_DEPENDENCIES,
        initial_dependencies={**ARM_CONTROLLER.initial_dependencies, "q_ref": ("elbow", *ARM_CONTROLLER.geometry)},
        description="Joint-space controller: IK of the task-space reference, then PID or computed torque per joint")


def described_controller_unit(arm) -> ControllerUnit:
    """The controller unit of the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm``."""
    return chain_controller_unit(load_description(arm))


@functools.cache
def chain_controller_unit(d) -> ControllerUnit:
    """The controller unit of the chain description ``d`` (a :class:`~fmu_plant.chain.ChainDescription`)."""
    def pose() -> tuple:
        # a regular pose (the first link horizontal, every further joint bent by 90 degrees; the plant's default
        # start, the chain stretched out, is singular for the law), at rest, the reference at its tip
        q0 = (0.0, *(math.pi / 2,) * (d.n - 1))
        return q0, tuple(float(x) for x in d.model().tip_position(q0))

    return ControllerUnit(d.name, described_controller_table(d), chain_unit(d), pose,
                          lambda cfg: cfg.controller, labels=True)


def described_declaration(arm) -> UnitDeclaration:
    """What the task-space controller FMU of the arm described by ``fmu_plant/arms/<arm>.toml`` (or the TOML file
    ``arm``) declares."""
    return described_controller_unit(arm).declaration()
