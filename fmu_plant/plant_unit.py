"""What sizes an arm's plant FMU and what it declares, whatever its FMI kind: :class:`PlantUnit` (its parameter
table, ``n`` joints, its task coordinates) and its :meth:`PlantUnit.declaration`; :data:`ARM_PLANT`, the paper's
3-joint arm; :func:`chain_unit` and :func:`described_unit`, an arm described as data (``fmu_plant/arms/<arm>.toml``);
the default start pose (:func:`start_pose`).

Imports :mod:`fmu_common` (no FMI adapter) and the plant's modules.
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from fmu_common.model_description import UnitDeclaration
from fmu_common.params import ParameterTable, Var, vec
from fmu_plant.arm import ArmEquations
from fmu_plant.chain import load_description
from fmu_plant.parameters import PLANT_TABLE, PlantConfig, chain_plant_table
from fmu_plant.plant import ArmPlantCore

__all__ = ["PlantUnit", "ARM_PLANT", "PLANT_VARIABLES", "described_unit", "described_declaration", "chain_unit",
           "StartPose", "start_pose"]


@dataclass(frozen=True)
class PlantUnit:
    """What one arm's plant FMU is made of, sized by the arm: ``n`` joints, the task coordinates ``task``.

    Attributes
    ----------
    name : str
        The arm's name.
    table : ParameterTable
        The parameters (a :class:`~fmu_plant.parameters.PlantConfig` with the arm's ``arm``).
    n : int
        Joints: ``tau``, ``q``, ``qd`` have ``n`` entries.
    task : tuple of str
        The tip's coordinates (``p``, ``v`` have ``m = len(task)`` entries).
    geometry : tuple of str
        The parameters the tip's position depends on (the model description's initial dependencies).
    arm : callable
        The arm the core is built from, of the configuration's ``arm`` (an ``ArmParams`` or a ``ChainDescription``).
    description : str or None
        The FMU's description (None: none).
    """

    name: str
    table: ParameterTable
    n: int
    task: tuple
    geometry: tuple
    arm: Callable
    description: str | None = None

    @property
    def m(self) -> int:
        return len(self.task)

    @functools.cached_property
    def variables(self) -> list[Var]:
        """The FMU's variables: the parameters, then ``tau[1..n]``, ``grip``, ``q``, ``qd``, ``p[1..m]``,
        ``v[1..m]``."""
        n, m, axes = self.n, self.m, ", ".join(self.task)
        return [
            *self.table.variables(),
            *vec("tau", "input", "N.m", "commanded joint torque (saturated at +-tau_max)", size=n),
            Var("grip", "input", "1", "gripper: >= 0.5 closed (the payload m_load is attached), < 0.5 open (none)"),
            *vec("q", "output", "rad", "joint angle", size=n),
            *vec("qd", "output", "rad/s", "joint velocity", size=n),
            *vec("p", "output", "m", f"tip position in base {axes}", size=m),
            *vec("v", "output", "m/s", f"tip velocity in base {axes}", size=m),
        ]

    @functools.cached_property
    def start(self) -> dict:
        """The parameters' start values: the defaults of the table's configuration."""
        return self.table.values()

    @functools.cached_property
    def _declaration(self) -> UnitDeclaration:
        g = self.geometry
        start = {v.name: self.start.get(v.name, 1.0 if v.name == "grip" else 0.0)   # tau: 0; the gripper holds
                 for v in self.variables if v.causality != "output"}                # the payload
        return UnitDeclaration(
            self.variables, start,
            output_dependencies={},    # no direct feedthrough: tau acts through the integration
            initial_dependencies={"q": ("q0[i]",), "qd": ("qd0[i]",), "p": ("q0", *g), "v": ("q0", "qd0", *g)},
            default_stop=4.0, description=self.description)

    def declaration(self) -> UnitDeclaration:
        """What the plant FMU declares: :attr:`variables`, their start values (the parameters' defaults, ``tau``
        0, ``grip`` 1), no direct feedthrough, the outputs' initial dependencies (``q``, ``qd`` on their own
        start, ``p``, ``v`` on ``q0``, ``qd0`` and :attr:`geometry`)."""
        return self._declaration


# the paper's arm: the sizes of its model (ArmEquations.n, .task)
ARM_PLANT = PlantUnit("arm", PLANT_TABLE, ArmEquations.n, ArmEquations.task, ("h0", "l2", "l3"),
                      lambda arm: arm,
                      "3-joint arm (waist, shoulder, elbow) with tip payload; torque-saturated, RK4")
PLANT_VARIABLES = ARM_PLANT.variables


@dataclass(frozen=True)
class StartPose:
    """The plant's default start with the default arm: ``q`` (IK of
    :data:`fmu_plant.parameters.DEFAULT_TIP`, elbow up), at rest, and ``p``, the tip position of ``q``."""

    q: tuple
    p: tuple


@functools.cache
def start_pose() -> StartPose:
    cfg = PlantConfig()
    q = cfg.q0
    return StartPose(q=q, p=tuple(float(x) for x in ArmPlantCore(cfg.arm).model.tip_position(q)))


def described_unit(arm) -> PlantUnit:
    """The plant unit of the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm`` (a path: in an
    FMU, the description it carries in its resources; :func:`fmu_plant.chain.load_description`)."""
    return chain_unit(load_description(arm))


def described_declaration(arm) -> UnitDeclaration:
    """What the plant FMU of the arm described by ``fmu_plant/arms/<arm>.toml`` (or the TOML file ``arm``)
    declares."""
    return described_unit(arm).declaration()


@functools.cache
def chain_unit(d) -> PlantUnit:
    """The plant unit of the chain description ``d`` (a :class:`~fmu_plant.chain.ChainDescription`)."""
    return PlantUnit(d.name, chain_plant_table(d), d.n, d.task, ("length", "base_height"), lambda a: a.description())
