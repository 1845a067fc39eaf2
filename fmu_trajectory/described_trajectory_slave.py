"""FMI 2.0 co-simulation slave of the trajectory of an arm described as data: the references in base x, y, z,
output along the arm's task axes (:func:`fmu_trajectory.trajectory_fmi.task_trajectory`).

A template: the build (``arm_app/build.py``) writes one copy per arm with ``@ARM@``, the axes (the description's
``task``), the start values of its lift and the class name replaced. pythonfmu 0.7 executes this file again at
every instantiation (``docs/reliability.md``): the class body stays small.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_trajectory.trajectory_fmi`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy)
from fmu_trajectory.trajectory_fmi import task_trajectory

ARM = "@ARM@"
AXES = "@AXES@"
START = "@START@"  # the arm's lift from the tip of its start pose
Fmi2Slave = task_trajectory(AXES, START)
# pythonfmu's loader looks for "class X(Fmi2Slave):"


class DescribedTrajectory(Fmi2Slave):
    """The task-space reference p_ref, v_ref, a_ref of the paper's experiments along an arm's task axes."""

    description = "@DESCRIPTION@"
