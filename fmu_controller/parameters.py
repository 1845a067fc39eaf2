"""The controllers' parameter tables (:mod:`fmu_common.params`): :data:`CONTROLLER_TABLE` (TaskSpaceController,
:class:`~fmu_controller.controller.ControllerConfig`), :data:`JOINT_CONTROLLER_TABLE` (JointPidController,
:class:`~fmu_controller.joint_controller.JointControllerConfig`, with each law's own gains :data:`JOINT_GAINS`
mapped by :func:`joint_gains_from` and :func:`joint_gain_values`) and :func:`described_controller_table` (the
task-space controller of a chain described as data, sized by it). The nominal models sit under ``nominal.``; the
variables and their units: ``docs/interface.md``.

Imports: :mod:`fmu_common`, :mod:`fmu_plant` (the arms' tables), the controllers' modules.
"""
from __future__ import annotations

import dataclasses
import functools

from fmu_common.bounds import bounded, field_bounds
from fmu_common.errors import InvalidParameterError
from fmu_common.params import Nested, Param, ParameterTable
from fmu_plant.arm import ArmEquations
from fmu_plant.chain import ChainDescription
from fmu_plant.parameters import ARM_TABLE, chain_params_table, chain_params_type

from .controller import ControllerConfig
from .joint_controller import LAWS, JointControllerConfig
from .payload_estimator import ESTIMATORS

__all__ = ["CONTROLLER_TABLE", "JOINT_CONTROLLER_TABLE", "JOINT_GAINS", "NOMINAL", "joint_gain_values",
           "joint_gains_from", "described_controller_table"]

NOMINAL = Nested("nominal", ARM_TABLE, "nominal.", shared=("tau_max",), describe="nominal model: ")

_TAU_MAX = Param("tau_max", "N.m", "torque limit assumed for anti-windup, joint")
_ANTI_WINDUP = Param("anti_windup", None, "hold the integrators while a torque exceeds tau_max", bool)
_SINGULAR_TOL = Param("singular_tol", "1", "reject poses with r/(l2+l3) or |sin q3| below this")

def _controller_entries(m: int, nominal: Nested, singular_tol: Param = _SINGULAR_TOL) -> list:
    """The TaskSpaceController's table entries for ``m`` task axes and the nominal model's entry ``nominal``."""
    return [
        Param("dx_max", "m", "maximum acceptable position deviation (Bryson weight)"),
        Param("dv_max", "m/s", "maximum acceptable velocity deviation, 0 for none (no velocity weight)", infinity=0.0),
        Param("u_max", "m/s2", "maximum acceptable feedback acceleration"),
        Param("zeta_min", "1", "minimum relative damping per axis (0: as designed, 1: no overshoot)"),
        Param("integral", None, "integral action on axis", bool, size=m),
        # max: FMI's part of the per-axis design check (ControllerConfig.gains, axis by axis with the other reasons,
        # as the traced C tsc_gains), not a field bound, which check_fields would test before every axis's design
        Param("K_I", "1/s3", "integral gain on axis, < 0; 0 takes the rule g^2/(5 g_vel)", size=m, sentinel=0.0,
              max=0.0),
        Param("feedforward", None, "acceleration feedforward (eq. 13)", bool),
        _TAU_MAX,
        _ANTI_WINDUP,
        singular_tol,
        Param("payload_estimation", None, "estimate the payload mass at the tip online and add it to the model of "
              "eq. (7)", bool),
        Param("estimator_bandwidth", "rad/s", "payload estimator bandwidth lambda_m, >= 0; 0 takes the rule "
              "sqrt(-g_pos) of the slowest axis"),
        Param("regressor_bandwidth", "rad/s", "bandwidth of the estimator's regressor filter, >= 0; 0 takes 5 "
              "lambda_m"),
        Param("m_load_hat0", "kg", "initial payload estimate, in [m_load_hat_min, m_load_hat_max]"),
        Param("m_load_hat_min", "kg", "lower bound of the payload estimate, >= 0"),
        Param("m_load_hat_max", "kg", "upper bound of the payload estimate, >= m_load_hat0"),
        Param("estimator_kind", None, "payload estimator, gradient: normalised gradient, mass at the tip, iv: "
              "instrumental variables with forgetting, robust to measurement noise", str, name="estimator",
              choices=ESTIMATORS),
        Param("velocity_filter", "rad/s", "crossover of the law's complementary filter of the measured angles' "
              "differences and velocities (0: none)"),
        Param("limit_scaling", None, "scale the commanded task acceleration to the torque limits tau_max (else the "
              "actuators clip each joint)", bool),
        Param("estimate_com", None, "with estimator 'iv': also estimate the payload's first moments (centre of mass)",
              bool),
        nominal,
    ]


CONTROLLER_TABLE = ParameterTable(ControllerConfig, _controller_entries(ArmEquations.m, NOMINAL))

# ---------------------------------------------------------------------- a chain described as data
_CHAIN_SINGULAR_TOL = Param("singular_tol", "1", "reject poses whose normalised manipulability is below this")
# ControllerConfig's fields of one entry per task axis (m) or per joint (n)
_AXIS_FIELDS, _JOINT_FIELDS = ("dx_max", "dv_max", "u_max"), ("tau_max",)


@functools.cache
def described_controller_config(description: ChainDescription) -> type:
    """The TaskSpaceController's configuration as the FMU of the chain ``description`` exposes it: the fields of
    :class:`~fmu_controller.controller.ControllerConfig`, the per-axis ones of ``m`` entries and ``tau_max`` of
    ``n`` (default: the joints'), and ``nominal`` the chain's flat parameters
    (:func:`fmu_plant.parameters.chain_params_type`, default: the description's values). Its ``controller`` is
    the checked ControllerConfig (the nominal model a :class:`~fmu_plant.chain.ChainDescription`); the
    configuration's fields hold that one's values (one number for all entries expanded)."""
    d, params = description, chain_params_type(description)
    sizes = {**dict.fromkeys(_AXIS_FIELDS, d.m), **dict.fromkeys(_JOINT_FIELDS, d.n)}
    fields = []
    for f in dataclasses.fields(ControllerConfig):
        if f.name == "nominal":
            fields.append(("nominal", params, dataclasses.field(default_factory=params)))
        elif f.name in sizes:
            bounds, _ = field_bounds(ControllerConfig, f.name)
            default = tuple(j.tau_max for j in d.joints) if f.name == "tau_max" else f.default
            fields.append((f.name, tuple, bounded(default, bounds=dataclasses.replace(bounds, optional=False),
                                                  size=sizes[f.name])))
        else:
            fields.append((f.name, f.type, dataclasses.field(default=f.default, metadata=f.metadata)))

    def post_init(self) -> None:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "nominal"}
        cfg = ControllerConfig(**values, nominal=self.nominal.description())
        for name in values:                      # the checked values (sized, converted)
            object.__setattr__(self, name, getattr(cfg, name))
        object.__setattr__(self, "controller", cfg)

    return dataclasses.make_dataclass(f"{d.name.capitalize()}ControllerConfig", fields, frozen=True, namespace={
        "__post_init__": post_init, "__doc__": f"The TaskSpaceController's parameters on the chain {d.name!r}."})


@functools.cache
def described_controller_table(description: ChainDescription) -> ParameterTable:
    """The TaskSpaceController FMU's parameter table on the chain ``description``: the entries of
    :data:`CONTROLLER_TABLE` sized by the chain (``m`` task axes, ``n`` joints), the nominal model the chain's
    parameters under ``nominal.`` (the torque limits the controller's own ``tau_max``). Its configuration type is
    :func:`described_controller_config`."""
    nominal = Nested("nominal", chain_params_table(description), "nominal.", shared=("tau_max",),
                     describe="nominal model: ")
    return ParameterTable(described_controller_config(description),
                          _controller_entries(description.m, nominal, _CHAIN_SINGULAR_TOL))

_LAW = Param("law", None, "control law, pid: no model, computed-torque: the nominal model", str, choices=LAWS)
JOINT_CONTROLLER_TABLE = ParameterTable(JointControllerConfig, [
    _LAW,
    Param("elbow", None, "inverse-kinematics branch, up: q3 < 0, down: q3 > 0", str, choices=("up", "down")),
    Param("omega", "1/s", "design bandwidth per joint"),
    Param("zeta", "1", "design relative damping per joint"),
    Param("m_load_max", "kg", "largest payload assumed when tuning the PID for the worst case"),
    Param("integral", None, "integral action on joint", bool, size=ArmEquations.n),
    Param("feedforward", None, "joint acceleration feedforward (computed torque)", bool),
    _TAU_MAX,
    _ANTI_WINDUP,
    _SINGULAR_TOL,
    NOMINAL,
])

_GAIN_NAMES = ("kp", "kd", "ki")
_GAIN_WORDS = ("proportional", "derivative", "integral")
_LAWS = {  # law -> (prefix of its gains' FMI names, the gains' units, its name in descriptions)
    "pid": ("", ("N.m/rad", "N.m.s/rad", "N.m/(rad.s)"), "PID"),
    "computed-torque": ("ct.", ("1/s2", "1/s", "1/s3"), "computed-torque"),
}
GAIN_PARAMS = {
    law: tuple(Param(g, unit, f"{word} {w} gain of joint, 0: tuned (law '{law}')", name=prefix + g,
                     sentinel=0.0).with_field_bounds(JointControllerConfig)
               for g, unit, w in zip(_GAIN_NAMES, units, _GAIN_WORDS))
    for law, (prefix, units, word) in _LAWS.items()
}
JOINT_GAINS = [v for params in GAIN_PARAMS.values() for p in params for v in p.variables()]


def joint_gains_from(values) -> dict:
    """``{"kp": ..., "kd": ..., "ki": ...}`` of the law ``values["law"]`` (None where tuned).

    Raises
    ------
    InvalidParameterError
        A non-zero gain of the other law: it would have no effect.
    """
    law = values["law"]
    if not isinstance(law, str):     # the FMU's Integer code of the law
        try:
            law = _LAW.label(law)
        except ValueError:           # JOINT_CONTROLLER_TABLE.config names the valid codes
            return {}
    if law not in GAIN_PARAMS:       # JointControllerConfig names the valid laws
        return {}
    for other, params in GAIN_PARAMS.items():
        if other == law:
            continue
        for p in params:
            for name in p.fmi_names():
                if values[name] != 0.0:
                    used = GAIN_PARAMS[law][_GAIN_NAMES.index(p.field)].fmi_names()[0].partition("[")[0]
                    raise InvalidParameterError(f"{name} = {values[name]!r} has no effect with law = {law!r} "
                                                f"(it uses {used})")
    return {p.field: p.from_fmi(tuple(values[n] for n in p.fmi_names())) for p in GAIN_PARAMS[law]}


def joint_gain_values(config: JointControllerConfig) -> dict:
    """The FMI values of ``config``'s gains: its law's (the sentinel 0 where tuned), 0 for the other law's."""
    out = {}
    for law, params in GAIN_PARAMS.items():
        for p in params:
            value = getattr(config, p.field) if law == config.law else (None,) * ArmEquations.n
            out.update(zip(p.fmi_names(), p.to_fmi(value)))
    return out
