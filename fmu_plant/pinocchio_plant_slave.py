"""FMI 2.0 co-simulation slave ``PinocchioArmPlant``: the same interface as ArmPlant, with the
forward dynamics and tip kinematics of Pinocchio on a URDF generated from the same parameters
(:mod:`fmu_plant.pinocchio_arm`). It needs the ``pin`` package in the host's Python.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_plant.pinocchio_arm`, :mod:`fmu_plant.plant_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
from fmu_plant.pinocchio_arm import PinocchioArm
from fmu_plant.plant_slave import PlantSlave as Fmi2Slave  # pythonfmu's loader looks for "class X(Fmi2Slave):"


class PinocchioArmPlant(Fmi2Slave):
    """The 3-joint arm with Pinocchio's articulated-body dynamics (pin.aba) on a generated URDF."""

    description = "3-joint arm, dynamics from Pinocchio (pin.aba) on a URDF made from the parameters; RK4"

    def _dynamics(self, params):
        return PinocchioArm(params)

    def _tip(self, core):
        x = core.x
        return core.dynamics.tip(x[:3], x[3:])
