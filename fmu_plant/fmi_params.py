"""FMI variables of the arm's physical parameters, shared by the plant and the
controller's nominal model (names, units, descriptions, and the map to :class:`ArmParams`)."""
from fmu_common.slave import Var, vec
from fmu_plant.arm import ArmParams

_D = ArmParams()
_INERTIA = "principal inertia of link {} at its centre of mass: long axis, in-plane normal, joint axis"

ARM_PARAMETERS = [
    Var("I1", "parameter", "kg.m2", "waist inertia about the vertical axis", min=0.0),
    Var("h0", "parameter", "m", "height of the shoulder axis above the base"),
    Var("m2", "parameter", "kg", "mass of link 2", min=0.0),
    Var("m3", "parameter", "kg", "mass of link 3", min=0.0),
    Var("l2", "parameter", "m", "length of link 2", min=0.0),
    Var("l3", "parameter", "m", "length of link 3 (elbow to tip)", min=0.0),
    Var("lc2", "parameter", "m", "centre of mass of link 2 from the shoulder"),
    Var("lc3", "parameter", "m", "centre of mass of link 3 from the elbow"),
    *vec("I2", "parameter", "kg.m2", _INERTIA.format(2), min=0.0),
    *vec("I3", "parameter", "kg.m2", _INERTIA.format(3), min=0.0),
    *vec("friction", "parameter", "N.m.s/rad", "viscous friction of joint", min=0.0),
    Var("g", "parameter", "m/s2", "gravitational acceleration", min=0.0),
    Var("m_load", "parameter", "kg", "payload at the tip of link 3", min=0.0),
    Var("load_model", "parameter", None,
        "payload model: 'mass' (weight and inertia) or 'weight' (a constant downward force)", str),
    *vec("tau_max", "parameter", "N.m", "actuator torque limit of joint", min=0.0),
]


def arm_defaults(params: ArmParams = _D) -> dict:
    """FMI parameter values of an :class:`ArmParams` (names as in :data:`ARM_PARAMETERS`)."""
    out = {}
    for name in ("I1", "h0", "m2", "m3", "l2", "l3", "lc2", "lc3", "g", "m_load", "load_model"):
        out[name] = getattr(params, name)
    for name in ("I2", "I3", "friction", "tau_max"):
        for i, v in enumerate(getattr(params, name), start=1):
            out[f"{name}[{i}]"] = v
    return out


def arm_params_from(values: dict, prefix: str = "", tau_max=None) -> ArmParams:
    """Build :class:`ArmParams` from FMI parameter values (validated there).

    ``tau_max`` replaces the ``tau_max[i]`` parameters (the controller's nominal
    model has none of its own).
    """
    g = lambda n: values[prefix + n]  # noqa: E731
    vec3 = lambda n: tuple(values[f"{prefix}{n}[{i}]"] for i in (1, 2, 3))  # noqa: E731
    return ArmParams(I1=g("I1"), h0=g("h0"), m2=g("m2"), m3=g("m3"), l2=g("l2"), l3=g("l3"),
                     lc2=g("lc2"), lc3=g("lc3"), I2=vec3("I2"), I3=vec3("I3"), friction=vec3("friction"),
                     g=g("g"), m_load=g("m_load"), load_model=g("load_model"),
                     tau_max=vec3("tau_max") if tau_max is None else tau_max)
