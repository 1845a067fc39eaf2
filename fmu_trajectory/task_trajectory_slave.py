"""FMI 2.0 co-simulation slave ``TaskTrajectory``: the reference of exp1 or exp2 (the variables and
their map to :mod:`fmu_trajectory.trajectory` are :class:`fmu_trajectory.trajectory_fmi.TrajectorySlave`).

pythonfmu 0.7 executes this file again at every instantiation and keeps what its class body
creates (``docs/reliability.md``): the class only names the FMU.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_trajectory.trajectory_fmi`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
# pythonfmu's loader looks for "class X(Fmi2Slave):"
from fmu_trajectory.trajectory_fmi import TrajectorySlave as Fmi2Slave


class TaskTrajectory(Fmi2Slave):
    """Task-space reference p_ref, v_ref, a_ref of the paper's experiments."""
    # its FMU's description is the unit's (fmu_trajectory.trajectory_unit.DESCRIPTION)
