"""The controllers' parameter tables (:mod:`fmu_common.params`).

:data:`CONTROLLER_TABLE` maps :class:`fmu_controller.controller.ControllerConfig`
(TaskSpaceController), :data:`JOINT_CONTROLLER_TABLE`
:class:`fmu_controller.joint_controller.JointControllerConfig`
(JointPidController) to FMI parameters. Both nominal models are the arm's table
under ``nominal.``, with the torque limits taken from the controller's own
``tau_max``.
"""
from __future__ import annotations

from fmu_common.params import Nested, Param, ParameterTable
from fmu_plant.parameters import ARM_TABLE

from .controller import ControllerConfig
from .joint_controller import JointControllerConfig

__all__ = ["CONTROLLER_TABLE", "JOINT_CONTROLLER_TABLE", "NOMINAL"]

NOMINAL = Nested("nominal", ARM_TABLE, "nominal.", shared=("tau_max",), describe="nominal model: ")

_TAU_MAX = Param("tau_max", "N.m", "torque limit assumed for anti-windup, joint", size=3, minimum=0.0)
_ANTI_WINDUP = Param("anti_windup", None, "hold the integrators while a torque exceeds tau_max", bool)
_SINGULAR_TOL = Param("singular_tol", "1", "reject poses with r/(l2+l3) or |sin q3| below this",
                      minimum=0.0, maximum=1.0)

CONTROLLER_TABLE = ParameterTable(ControllerConfig, [
    Param("dx_max", "m", "maximum acceptable position deviation (Bryson weight)", size=3, minimum=0.0),
    Param("dv_max", "m/s", "maximum acceptable velocity deviation, INF for none", size=3, minimum=0.0,
          allow_inf=True),
    Param("u_max", "m/s2", "maximum acceptable feedback acceleration", size=3, minimum=0.0),
    Param("zeta_min", "1", "minimum relative damping per axis (0: as designed, 1: no overshoot)", minimum=0.0),
    Param("integral", None, "integral action on axis", bool, size=3),
    Param("K_I", "1/s3", "integral gain on axis, < 0; 0 takes the rule g^2/(5 g_vel)", size=3, sentinel=0.0,
          maximum=0.0),
    Param("feedforward", None, "acceleration feedforward (eq. 13)", bool),
    _TAU_MAX,
    _ANTI_WINDUP,
    _SINGULAR_TOL,
    NOMINAL,
])

JOINT_CONTROLLER_TABLE = ParameterTable(JointControllerConfig, [
    Param("law", None, "control law: 'pid' (no model) or 'computed-torque' (nominal model)", str),
    Param("elbow", None, "inverse-kinematics branch: 'up' (q3 < 0) or 'down' (q3 > 0)", str),
    Param("omega", "1/s", "design bandwidth per joint", minimum=0.0),
    Param("zeta", "1", "design relative damping per joint", minimum=0.0),
    Param("m_load_max", "kg", "largest payload assumed when tuning the PID for the worst case", minimum=0.0),
    Param("kp", None, "proportional gain of joint, 0: tuned (pid: N.m/rad, computed torque: 1/s2)", size=3,
          sentinel=0.0, minimum=0.0),
    Param("kd", None, "derivative gain of joint, 0: tuned (pid: N.m.s/rad, computed torque: 1/s)", size=3,
          sentinel=0.0, minimum=0.0),
    Param("ki", None, "integral gain of joint, 0: tuned (pid: N.m/(rad.s), computed torque: 1/s3)", size=3,
          sentinel=0.0, minimum=0.0),
    Param("integral", None, "integral action on joint", bool, size=3),
    Param("feedforward", None, "joint acceleration feedforward (computed torque)", bool),
    _TAU_MAX,
    _ANTI_WINDUP,
    _SINGULAR_TOL,
    NOMINAL,
])
