"""FMI 2.0 co-simulation slave ``ArmPlant``: the arm with the hand-derived dynamics of
:mod:`fmu_plant.arm` (the shared variable map is :class:`fmu_plant.plant_slave.PlantSlave`).

pythonfmu 0.7 executes this file again at every instantiation and keeps what its class body
creates (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_plant.plant_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
# pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_plant.plant_slave import PlantSlave as Fmi2Slave


class ArmPlant(Fmi2Slave):
    """The 3-joint arm of the paper's Section 4: torques in, joint and tip motion out."""
    # its FMU's description is the unit's (fmu_plant.plant_unit.ARM_PLANT)
