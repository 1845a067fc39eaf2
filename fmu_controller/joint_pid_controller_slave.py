"""FMI 2.0 co-simulation slave ``JointPidController``: a drop-in replacement for TaskSpaceController
(the same inputs, and ``tau``) that controls each joint on its own error, a thin map to
:class:`fmu_controller.joint_controller.JointControllerCore` (no equation is written here; the map is
:class:`fmu_controller.controller_slave.JointPidSlave`).

pythonfmu 0.7 executes this file again at every instantiation and keeps what its class body
creates (``docs/reliability.md``): the class only names the FMU.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_controller.controller_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
# the loader looks for "class X(Fmi2Slave):"
from fmu_controller.controller_slave import JointPidSlave as Fmi2Slave


class JointPidController(Fmi2Slave):
    """Joint-space baseline: inverse kinematics of the reference, then PID (no model) or computed torque per joint."""
    # its FMU's description is the unit's (fmu_controller.controller_unit.joint_pid_declaration)
