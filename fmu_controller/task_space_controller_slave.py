"""FMI 2.0 co-simulation slave ``TaskSpaceController``: a thin map from FMI variables to
:class:`fmu_controller.controller.TaskSpaceControllerCore` (no equation is written here; the map is
:class:`fmu_controller.controller_slave.TaskSpaceSlave`).

Timing: at every communication point the outputs are the control law applied to
the inputs and integral state of that moment (computed when read, after the
inputs were set). ``doStep(t, h)`` integrates the error at ``t`` over ``h``.

pythonfmu 0.7 executes this file again at every instantiation and keeps what its class body
creates (``docs/reliability.md``): the class only names the FMU.

Imports: :mod:`fmu_common.host_env`, :mod:`fmu_controller.controller_slave`.
"""
import fmu_common.host_env  # noqa: F401  first: the build's package directories (numpy, pinocchio)
# the loader looks for "class X(Fmi2Slave):"
from fmu_controller.controller_slave import TaskSpaceSlave as Fmi2Slave


class TaskSpaceController(Fmi2Slave):
    """Exact linearisation (eq. 7) plus task-space LQR-PI with feedforward (eqs. 11-13)."""
    # its FMU's description is the unit's (fmu_controller.controller_unit.ARM_CONTROLLER)
