"""The arms' and the plants' parameter tables (:mod:`fmu_common.params`).

:data:`ARM_TABLE` maps :class:`fmu_plant.arm.ArmParams` to FMI variables; the
plant FMU exposes it flat, the controllers' nominal model under ``nominal.``.
:data:`PLANT_TABLE` adds the plant's initial state and sub-steps
(:class:`PlantConfig`). :func:`chain_plant_table` makes the same for a chain described as data
(:class:`fmu_plant.chain.ChainDescription`): its links' and joints' fields as vectors of ``n``.

Imports :mod:`fmu_common` and the plant's modules.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

from fmu_common.bounds import NON_NEGATIVE, bounded, check_fields, field_bounds
from fmu_common.params import Nested, Param, ParameterTable

from .arm import LOAD_MODELS, ArmEquations, ArmModel, ArmParams
from .chain import ChainDescription, Joint, Link, com_rule
from .integration import MAX_SUBSTEPS, SUBSTEPS
from .sensor import SensorModel

__all__ = ["ARM_TABLE", "PLANT_TABLE", "PlantConfig", "DEFAULT_TIP", "MAX_SUBSTEPS", "SUBSTEPS", "chain_params_type",
           "chain_params_table", "chain_plant_table", "com_rules"]

DEFAULT_TIP = (0.8, 0.0, 0.6)   # the plant's default start: the tip at the start of exp2, elbow up

_INERTIA = "principal inertia of link {} at its centre of mass: long axis, in-plane normal, joint axis"

ARM_TABLE = ParameterTable(ArmParams, [
    Param("I1", "kg.m2", "waist inertia about the vertical axis"),
    Param("h0", "m", "height of the shoulder axis above the base"),
    Param("m2", "kg", "mass of link 2"),
    Param("m3", "kg", "mass of link 3"),
    Param("l2", "m", "length of link 2"),
    Param("l3", "m", "length of link 3 (elbow to tip)"),
    # min: FMI's part of ARM_RULES["lc2"] (0 <= lc2 <= l2, one check with one message), not a field bound
    Param("lc2", "m", "centre of mass of link 2 from the shoulder", min=0.0),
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
    q0, qd0 : n floats (the arm's joints, ``ArmEquations.n``)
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
    q0: tuple = bounded(default_factory=_default_q0, size=ArmEquations.n)      # the arm's joints
    qd0: tuple = bounded((0.0,) * ArmEquations.n, size=ArmEquations.n)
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


_PLANT_ENTRIES = (
    Param("q0", "rad", "initial joint angle"),
    Param("qd0", "rad/s", "initial joint velocity"),
    Param("substeps", None, "RK4 sub-steps per communication step", int),
    Param("noise_seed", None, "random stream of the measurement noise", int),
    Param("q_noise", "rad", "standard deviation of the Gaussian noise on the measured joint angles"),
    Param("qd_noise", "rad/s", "standard deviation of the Gaussian noise on the measured joint velocities"),
    Param("q_resolution", "rad", "encoder quantisation step of the measured joint angles (0: none)"),
    Param("qd_resolution", "rad/s", "quantisation step of the measured joint velocities (0: none)"),
)
PLANT_TABLE = ParameterTable(PlantConfig, [Nested("arm", ARM_TABLE, ""), *_PLANT_ENTRIES])


# ---------------------------------------------------------------------- a chain described as data
# the fields of a chain's links and joints, each an FMI vector of n (one entry per link or joint)
_CHAIN_VECTORS = (
    (Link, "length", Param("length", "m", "length of link (joint axis to the next joint axis; the last: to the "
                           "tip)")),
    (Link, "mass", Param("mass", "kg", "mass of link")),
    (Link, "com", Param("com", "m", "centre of mass of link from its proximal joint, along the link")),
    (Link, "inertia", Param("inertia", "kg.m2", "moment of inertia of link at its centre of mass about the joint "
                            "axis")),
    (Joint, "friction", Param("friction", "N.m.s/rad", "viscous friction of joint")),
    (Joint, "tau_max", Param("tau_max", "N.m", "actuator torque limit of joint")),
)
# the description's own scalar fields
_CHAIN_SCALARS = (
    Param("g", "m/s2", "gravitational acceleration"),
    Param("base_height", "m", "height of the first joint axis above the base"),
    Param("m_load", "kg", "payload at the tip of the last link", tunable=True),
    Param("load_model", None, "payload model, mass: a point mass at the tip, weight: a constant downward force",
          str, choices=LOAD_MODELS),
)


def com_rules(n: int) -> tuple:
    """The rule of each link's centre of mass (:func:`fmu_plant.chain.com_rule`) on the FMU's ``com[i]``,
    ``length[i]``."""
    return tuple(com_rule(f"com[{i}]", f"length[{i}]") for i in range(1, n + 1))


@functools.cache
def chain_params_type(description: ChainDescription) -> type:
    """The flat configuration of the chain ``description`` as an FMU exposes it: a frozen dataclass whose fields
    are the links' and joints' fields as tuples of ``n`` (``length``, ``mass``, ``com``, ``inertia``,
    ``friction``, ``tau_max``) and the description's ``g``, ``base_height``, ``m_load``, ``load_model``, the
    defaults ``description``'s values. Each field carries the bounds its :class:`~fmu_plant.chain.Link`,
    :class:`~fmu_plant.chain.Joint` or :class:`~fmu_plant.chain.ChainDescription` field declares (one
    declaration); its ``description()`` is the checked :class:`~fmu_plant.chain.ChainDescription`."""
    d, n = description, description.n
    fields = []
    for owner, name, _ in _CHAIN_VECTORS:
        bounds, _ = field_bounds(owner, name)
        items = d.links if owner is Link else d.joints
        fields.append((name, tuple, bounded(tuple(getattr(x, name) for x in items),
                                            bounds=dataclasses.replace(bounds, optional=False), size=n)))
    for p in _CHAIN_SCALARS:
        declared = field_bounds(ChainDescription, p.field)
        default = getattr(d, p.field)
        fields.append((p.field, type(default), field(default=default) if declared is None else
                       bounded(default, bounds=declared[0])))

    def post_init(self) -> None:
        check_fields(self)                       # the declared bounds (also the FMU's)
        for i, rule in enumerate(com_rules(n)):  # the rule the bounds cannot express (also the C plant's)
            rule.check(self.com[i], self.length[i])
        self.description()

    def describe(self) -> ChainDescription:
        """The :class:`~fmu_plant.chain.ChainDescription` of these values (checked)."""
        return ChainDescription(
            name=d.name, links=tuple(Link(*v) for v in zip(self.length, self.mass, self.com, self.inertia)),
            joints=tuple(Joint(f, t) for f, t in zip(self.friction, self.tau_max)), g=self.g,
            base_height=self.base_height, m_load=self.m_load, load_model=self.load_model)

    return dataclasses.make_dataclass(f"{d.name.capitalize()}Params", fields, frozen=True, namespace={
        "__post_init__": post_init, "description": describe, "n": n,
        "__doc__": f"The parameters of the chain {d.name!r} ({n} joints)."})


@functools.cache
def chain_params_table(description: ChainDescription) -> ParameterTable:
    """The parameter table of :func:`chain_params_type` (the links' and joints' vectors, then the scalars): the
    plant FMU's arm, flat, and the task-space controller's nominal model under ``nominal.``."""
    return ParameterTable(chain_params_type(description), [*(entry for _, _, entry in _CHAIN_VECTORS),
                                                           *_CHAIN_SCALARS])


@functools.cache
def chain_plant_table(description: ChainDescription) -> ParameterTable:
    """The plant FMU's parameter table of the chain ``description``: :func:`chain_params_type` flat, then the
    entries of :data:`PLANT_TABLE` after the arm (``q0``, ``qd0`` of ``n``, default the description's start pose
    and rest; the sub-steps; the measurement noise). Its configuration type is a :class:`PlantConfig` whose
    ``arm`` is the chain's."""
    params, n = chain_params_type(description), description.n
    config = dataclasses.make_dataclass(f"{description.name.capitalize()}PlantConfig", [
        ("arm", params, field(default_factory=params)),
        ("q0", tuple, bounded(description.start, size=n)),
        ("qd0", tuple, bounded((0.0,) * n, size=n))], bases=(PlantConfig,), frozen=True)
    return ParameterTable(config, [Nested("arm", chain_params_table(description), ""), *_PLANT_ENTRIES])
