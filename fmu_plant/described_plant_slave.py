"""FMI 2.0 co-simulation slave of the plant of an arm described as data (``fmu_plant/arms/<arm>.toml``): the
slave class :class:`fmu_plant.plant_slave.PlantSlave` sized by the description (:func:`described_plant`).

A template: the build (``arm_app/build.py``) writes one copy per arm with ``@ARM@`` and the class name replaced;
the description ships in the FMU's resources (``fmu_plant/arms/``). pythonfmu 0.7 executes this file again
at every instantiation (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_plant.plant_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy)
import sys
from pathlib import Path

from fmu_plant.plant_slave import described_plant

ARM = "@ARM@"
# the description in this instance's resources (pythonfmu puts them first on sys.path before it runs this file), not
# the one in the folder of the fmu_plant that the process imported first (another FMU's resources, perhaps removed
# since); where there is none (the build reads this file where it was written), the package's
_OWN = [p for p in (Path(d, "fmu_plant", "arms", f"{ARM}.toml") for d in sys.path if isinstance(d, str)) if p.is_file()]
Fmi2Slave = described_plant(_OWN[0] if _OWN else ARM)
# pythonfmu's loader looks for "class X(Fmi2Slave):"


class DescribedPlant(Fmi2Slave):
    """A planar chain's plant: torques in, joint and tip motion out."""

    description = "@DESCRIPTION@"
