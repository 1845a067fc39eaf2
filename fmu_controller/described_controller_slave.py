"""FMI 2.0 co-simulation slave of the task-space controller of an arm described as data
(``fmu_plant/arms/<arm>.toml``): :class:`fmu_controller.controller_slave.TaskSpaceSlave` sized by the description
(:func:`~fmu_controller.controller_slave.described_controller`).

A template: the build (``arm_app/build.py``) writes one copy per arm with ``@ARM@`` and the class name replaced;
the description ships in the FMU's resources (``fmu_plant/arms/``). pythonfmu 0.7 executes this file again
at every instantiation (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_controller.controller_slave`, :mod:`fmu_plant.chain`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy)
from fmu_controller.controller_slave import described_controller
from fmu_plant.chain import carried_description

ARM = "@ARM@"
Fmi2Slave = described_controller(carried_description(ARM))      # the description in this instance's resources
# pythonfmu's loader looks for "class X(Fmi2Slave):"


class DescribedController(Fmi2Slave):
    """A planar chain's task-space controller: joint motion and the reference in, torques out."""

    description = "@DESCRIPTION@"
