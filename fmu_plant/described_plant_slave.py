"""FMI 2.0 co-simulation slave of the plant of an arm described as data (``fmu_plant/arms/<arm>.toml``): the
slave class :class:`fmu_plant.plant_slave.PlantSlave` sized by the description (:func:`described_plant`).

A template: the build (``arm_app/build.py``) writes one copy per arm with ``@ARM@`` and the class name replaced;
the description ships in the FMU's resources (``fmu_plant/arms/``). pythonfmu 0.7 executes this file again
at every instantiation (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_plant.chain`, :mod:`fmu_plant.plant_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy)
from fmu_plant.chain import carried_description
from fmu_plant.plant_slave import described_plant

ARM = "@ARM@"
Fmi2Slave = described_plant(carried_description(ARM))      # the description in this instance's resources
# pythonfmu's loader looks for "class X(Fmi2Slave):"


class DescribedPlant(Fmi2Slave):
    """A planar chain's plant: torques in, joint and tip motion out."""

    description = "@DESCRIPTION@"
