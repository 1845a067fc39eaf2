"""The arm's and the plant's parameter tables (:mod:`fmu_common.params`).

:data:`ARM_TABLE` maps :class:`fmu_plant.arm.ArmParams` to FMI variables; the
plant FMU exposes it flat, the controllers' nominal model under ``nominal.``.
:data:`PLANT_TABLE` adds the plant's initial state and sub-steps
(:class:`PlantConfig`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fmu_common.bounds import NON_NEGATIVE, bounded, check_fields
from fmu_common.params import Nested, Param, ParameterTable

from .arm import LOAD_MODELS, ArmModel, ArmParams
from .plant import MAX_SUBSTEPS, SUBSTEPS
from .sensor import SensorModel

__all__ = ["ARM_TABLE", "PLANT_TABLE", "PlantConfig", "DEFAULT_TIP", "MAX_SUBSTEPS", "SUBSTEPS"]

DEFAULT_TIP = (0.8, 0.0, 0.6)   # the plant's default start: the tip at the start of exp2, elbow up

_INERTIA = "principal inertia of link {} at its centre of mass: long axis, in-plane normal, joint axis"

ARM_TABLE = ParameterTable(ArmParams, [
    Param("I1", "kg.m2", "waist inertia about the vertical axis"),
    Param("h0", "m", "height of the shoulder axis above the base"),
    Param("m2", "kg", "mass of link 2"),
    Param("m3", "kg", "mass of link 3"),
    Param("l2", "m", "length of link 2"),
    Param("l3", "m", "length of link 3 (elbow to tip)"),
    Param("lc2", "m", "centre of mass of link 2 from the shoulder", min=0.0),    # ARM_RULES["lc2"]: on the link
    Param("lc3", "m", "centre of mass of link 3 from the elbow", min=0.0),
    Param("I2", "kg.m2", _INERTIA.format(2)),
    Param("I3", "kg.m2", _INERTIA.format(3)),
    Param("friction", "N.m.s/rad", "viscous friction of joint"),
    Param("g", "m/s2", "gravitational acceleration"),
    Param("m_load", "kg", "payload at the tip of link 3", tunable=True),
    Param("load_model", None, "payload model, mass: weight and inertia, weight: a constant downward force", str,
          choices=LOAD_MODELS),
    Param("tau_max", "N.m", "actuator torque limit of joint"),
    Param("load_com", "m", "payload centre of mass in link 3's tip frame (x along the link, y along the joint "
          "axis: 0, z normal to the link in the arm's plane)"),
    Param("load_inertia", "kg.m2", "payload moment of inertia at its centre of mass about the tip frame's axis"),
    Param("load_inertia_xz", "kg.m2", "payload product of inertia Ixz = -integral(x z dm) at its centre of mass"),
])


def _default_q0() -> tuple:
    return tuple(float(v) for v in ArmModel(ArmParams()).inverse_kinematics(DEFAULT_TIP, elbow="up"))


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant FMU is configured with: the arm, its initial state, the RK4 sub-steps.

    Parameters
    ----------
    arm : ArmParams
        The true arm, payload included.
    q0, qd0 : 3 floats
        Initial joint angles (rad; default: the tip at :data:`DEFAULT_TIP`, elbow up)
        and velocities (rad/s).
    substeps : int
        RK4 sub-steps per communication step, 1 .. :data:`MAX_SUBSTEPS`.
    noise_seed : int
        The measurement noise's random stream (:mod:`fmu_plant.sensor`).
    q_noise, qd_noise, q_resolution, qd_resolution : float
        Standard deviations of the noise on the measured angles (rad) and velocities (rad/s), and their
        quantisation steps (0: none); all 0: the outputs are the state.
    """

    arm: ArmParams = field(default_factory=ArmParams)
    q0: tuple = bounded(default_factory=_default_q0, size=3)
    qd0: tuple = bounded((0.0, 0.0, 0.0), size=3)
    substeps: int = bounded(1, bounds=SUBSTEPS)
    noise_seed: int = bounded(0, integer=True, min=0, max=2 ** 31 - 1)
    q_noise: float = bounded(0.0, bounds=NON_NEGATIVE)
    qd_noise: float = bounded(0.0, bounds=NON_NEGATIVE)
    q_resolution: float = bounded(0.0, bounds=NON_NEGATIVE)
    qd_resolution: float = bounded(0.0, bounds=NON_NEGATIVE)

    def sensor(self) -> SensorModel:
        """The measurement model of these parameters."""
        return SensorModel(self.noise_seed, self.q_noise, self.qd_noise, self.q_resolution, self.qd_resolution)

    def __post_init__(self) -> None:
        check_fields(self)                       # the declared bounds (also the FMU's: PLANT_TABLE)


PLANT_TABLE = ParameterTable(PlantConfig, [
    Nested("arm", ARM_TABLE, ""),
    Param("q0", "rad", "initial joint angle"),
    Param("qd0", "rad/s", "initial joint velocity"),
    Param("substeps", None, "RK4 sub-steps per communication step", int),
    Param("noise_seed", None, "random stream of the measurement noise", int),
    Param("q_noise", "rad", "standard deviation of the Gaussian noise on the measured joint angles"),
    Param("qd_noise", "rad/s", "standard deviation of the Gaussian noise on the measured joint velocities"),
    Param("q_resolution", "rad", "encoder quantisation step of the measured joint angles (0: none)"),
    Param("qd_resolution", "rad/s", "quantisation step of the measured joint velocities (0: none)"),
])
