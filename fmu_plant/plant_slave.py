"""The pythonfmu adapter of the plant: :class:`PlantSlave` maps the declaration of a
:class:`~fmu_plant.plant_unit.PlantUnit` to :class:`fmu_plant.plant.ArmPlantCore` (no equation is written here).

:class:`PlantSlave` is the slave of the paper's 3-joint arm (:data:`ARM_PLANT`); :func:`described_plant` gives
the same class for an arm described as data (``fmu_plant/arms/<arm>.toml``). The FMU scripts
(``arm_plant_slave.py``, ``pinocchio_plant_slave.py``, ``described_plant_slave.py``) subclass them.

Imports :mod:`fmu_common` (:mod:`fmu_common.slave`: pythonfmu) and the plant's modules.
"""
from __future__ import annotations

import functools

from fmu_common.fmu_state import finite_numbers
from fmu_common.slave import SlaveBase
from fmu_plant.chain import load_description
from fmu_plant.plant import ArmPlantCore
from fmu_plant.plant_unit import (ARM_PLANT, PLANT_VARIABLES, PlantUnit, StartPose, chain_unit,
                                  described_unit, start_pose)

__all__ = ["PlantUnit", "PlantSlave", "ARM_PLANT", "PLANT_VARIABLES", "described_plant", "described_unit", "chain_unit",
           "StartPose", "start_pose"]


class PlantSlave(SlaveBase):
    """The 3-joint arm of the paper's Section 4: torques in, joint and tip motion out (another arm:
    :func:`described_plant`)."""

    UNIT = ARM_PLANT
    DECLARATION = ARM_PLANT.declaration()

    def __init__(self, **kwargs):
        self._y = None             # output values of the current state, or None
        super().__init__(**kwargs)

    @classmethod
    def of(cls, unit: PlantUnit) -> type:
        """This slave class for the plant ``unit`` (its declaration: variables, start values and dependencies)."""
        return type(f"{unit.name.capitalize()}PlantSlave", (cls,), {
            "UNIT": unit, "DECLARATION": unit.declaration(), "__module__": cls.__module__})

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


def described_plant(arm) -> type:
    """:class:`PlantSlave` for the arm described by ``fmu_plant/arms/<arm>.toml`` or the TOML file ``arm`` (the
    file is read at each call; one class per description and process)."""
    return _plant(load_description(arm))


@functools.cache
def _plant(d) -> type:
    return PlantSlave.of(chain_unit(d))
