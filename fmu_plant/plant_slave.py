"""What the plant FMUs share: the FMI variables of an arm's plant and their map to
:class:`fmu_plant.plant.ArmPlantCore` (no equation is written here).

:class:`PlantUnit` says what sizes a plant: its parameter table, ``n`` joints, its task coordinates.
:class:`PlantSlave` is the slave of the paper's 3-joint arm (:data:`ARM_PLANT`); :func:`described_plant` gives
the same class for an arm described as data (``fmu_plant/arms/<arm>.toml``). The FMU scripts
(``arm_plant_slave.py``, ``pinocchio_plant_slave.py``, ``described_plant_slave.py``) subclass them.

Imports :mod:`fmu_common` and the plant's modules.
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from fmu_common.fmu_state import finite_numbers
from fmu_common.params import ParameterTable, Var, vec
from fmu_common.slave import SlaveBase
from fmu_plant.arm import ArmEquations
from fmu_plant.chain import load_description
from fmu_plant.parameters import PLANT_TABLE, PlantConfig, chain_plant_table
from fmu_plant.plant import ArmPlantCore

__all__ = ["PlantUnit", "PlantSlave", "ARM_PLANT", "PLANT_VARIABLES", "described_plant", "described_unit", "chain_unit",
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
    """

    name: str
    table: ParameterTable
    n: int
    task: tuple
    geometry: tuple
    arm: Callable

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


# the paper's arm: the sizes of its model (ArmEquations.n, .m), its tip in base x, y, z
ARM_PLANT = PlantUnit("arm", PLANT_TABLE, ArmEquations.n, ArmEquations.task, ("h0", "l2", "l3"),
                      lambda arm: arm)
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


class PlantSlave(SlaveBase):
    """The 3-joint arm of the paper's Section 4: torques in, joint and tip motion out (another arm:
    :func:`described_plant`)."""

    UNIT = ARM_PLANT
    VARIABLES = ARM_PLANT.variables
    OUTPUT_DEPENDENCIES = {}              # no direct feedthrough: tau acts through the integration
    INITIAL_DEPENDENCIES = {"q": ("q0[i]",), "qd": ("qd0[i]",), "p": ("q0", *ARM_PLANT.geometry),
                            "v": ("q0", "qd0", *ARM_PLANT.geometry)}
    DEFAULT_STOP = 4.0

    def __init__(self, **kwargs):
        self._y = None             # output values of the current state, or None
        super().__init__(**kwargs)

    @classmethod
    def of(cls, unit: PlantUnit) -> type:
        """This slave class for the plant ``unit`` (its variables, start values and dependencies)."""
        g = unit.geometry
        return type(f"{unit.name.capitalize()}PlantSlave", (cls,), {
            "UNIT": unit, "VARIABLES": unit.variables, "__module__": cls.__module__,
            "INITIAL_DEPENDENCIES": {"q": ("q0[i]",), "qd": ("qd0[i]",), "p": ("q0", *g), "v": ("q0", "qd0", *g)}})

    def default_value(self, var):
        # tau: 0; the gripper holds the payload
        return self.UNIT.start.get(var.name, 1.0 if var.name == "grip" else 0.0)

    def _dynamics(self, params):
        """The forward dynamics the core integrates (None: the arm's own model)."""
        return None

    def _tip(self, core):
        """Tip position and velocity of the core's state (:meth:`ArmPlantCore.tip`: the model's kinematics)."""
        return core.tip()

    def _build_core(self, values) -> ArmPlantCore:
        cfg = self.UNIT.table.config(values)
        arm = self.UNIT.arm(cfg.arm)
        return ArmPlantCore(arm, q0=cfg.q0, qd0=cfg.qd0, substeps=cfg.substeps, dynamics=self._dynamics(arm),
                            sensor=cfg.sensor())

    def _all_outputs(self):
        if self._y is None:                       # the outputs of the current state, once: x, then the tip
            core = self.core if self.core is not None else self._build_core(self.values)
            p, v = self._tip(core)          # the tip of the true state; q, qd as measured at this step
            y = (*core.measured(self.steps), *p, *v)
            if self.core is None:                 # parameters may still change
                return y
            self._y = y
        return self._y

    def _inputs_changed(self, names):
        if names is None:                         # a new core or state (before, outputs are not cached)
            self._y = None

    def _advance(self, t, h):
        core = self.core
        grip, closed, x = self.values["grip"], core.closed, core.x
        core.grip(grip)                           # at the start of the step: the gripper acts at t
        try:
            core.step(self.vector("tau"), h)
        except Exception:
            core.closed, core.x = closed, x       # a refused step changes nothing
            raise
        self._y = None

    def _internal_state(self):
        return {"x": list(self.core.x), "closed": [self.core.closed]}

    def _check_internal(self, internal):
        closed = finite_numbers("plant gripper state", internal["closed"], 1)
        if closed[0] not in (0.0, 1.0):
            raise ValueError(f"plant gripper state {closed[0]!r} is neither 0 nor 1")
        return {"x": finite_numbers("plant state x", internal["x"], 2 * self.UNIT.n), "closed": closed}

    def _restore_internal(self, core, internal):
        core.x = internal["x"]
        core.closed = internal["closed"][0]


def described_unit(arm) -> PlantUnit:
    """The plant unit of the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm`` (a path: in an
    FMU, the description it carries in its resources; :func:`fmu_plant.chain.load_description`)."""
    return chain_unit(load_description(arm))


def described_plant(arm) -> type:
    """:class:`PlantSlave` for the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm`` (the
    file is read at each call; one class per description and process)."""
    return _plant(load_description(arm))


@functools.cache
def chain_unit(d) -> PlantUnit:
    """The plant unit of the chain description ``d`` (a :class:`~fmu_plant.chain.ChainDescription`)."""
    return PlantUnit(d.name, chain_plant_table(d), d.n, d.task, ("length", "base_height"), lambda a: a.description())


@functools.cache
def _plant(d) -> type:
    return PlantSlave.of(chain_unit(d))
