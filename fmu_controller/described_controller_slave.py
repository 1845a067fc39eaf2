"""FMI 2.0 co-simulation slave of the task-space controller of an arm described as data
(``fmu_plant/arms/<arm>.toml``): :class:`fmu_controller.controller_slave.TaskSpaceSlave` sized by the description
(:func:`~fmu_controller.controller_slave.described_controller`).

A template: the build (``arm_app/build.py``) writes one copy per arm with ``@ARM@`` and the class name replaced;
the description ships in the FMU's resources (``fmu_plant/arms/``). pythonfmu 0.7 executes this file again
at every instantiation (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_controller.controller_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy)
import sys
from pathlib import Path

from fmu_controller.controller_slave import described_controller

ARM = "@ARM@"
# the description in this instance's resources (first on sys.path), else the package's (see
# fmu_plant/described_plant_slave.py)
_OWN = [p for p in (Path(d, "fmu_plant", "arms", f"{ARM}.toml") for d in sys.path if isinstance(d, str)) if p.is_file()]
Fmi2Slave = described_controller(_OWN[0] if _OWN else ARM)
# pythonfmu's loader looks for "class X(Fmi2Slave):"


class DescribedController(Fmi2Slave):
    """A planar chain's task-space controller: joint motion and the reference in, torques out."""

    description = "@DESCRIPTION@"
