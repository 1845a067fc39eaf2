"""A scenario's parameters as FMU variable values, per instance (plant, controller, trajectory).

This is the one place where the cores' parameter objects meet the FMUs' variable
names; the SSP files and the FMU master both take their values from here.
"""
from __future__ import annotations

from dataclasses import fields

from fmu_plant.fmi_params import arm_defaults

from .scenarios import Scenario

__all__ = ["fmu_parameters"]

_TRAJ_PREFIX = {"exp1": "square", "exp2": "lift"}


def _indexed(name, values):
    return {f"{name}[{i}]": v for i, v in enumerate(values, start=1)}


def fmu_parameters(sc: Scenario) -> dict[str, dict]:
    """``{"plant": {...}, "controller": {...}, "trajectory": {...}}`` for ``sc``.

    Every parameter is given explicitly (also those equal to the FMU's start
    value), so that a file written from it does not depend on the FMU's defaults.
    """
    plant = arm_defaults(sc.plant)
    plant.update(_indexed("q0", sc.q0))
    plant.update(_indexed("qd0", sc.qd0))
    plant["substeps"] = sc.substeps
    c = sc.controller
    ctrl = {}
    if sc.controller_kind == "task-space":
        for name in ("dx_max", "dv_max", "u_max", "integral", "tau_max"):
            ctrl.update(_indexed(name, getattr(c, name)))
        ctrl.update(_indexed("K_I", [0.0 if k is None else k for k in c.K_I]))
        ctrl.update(zeta_min=c.zeta_min, feedforward=c.feedforward, anti_windup=c.anti_windup,
                    singular_tol=c.singular_tol)
        ctrl.update({k: getattr(c, k) for k in ("payload_estimation", "estimator_bandwidth", "regressor_bandwidth",
                                                "m_load_hat0", "m_load_hat_min", "m_load_hat_max")})
    else:
        for name in ("integral", "tau_max"):
            ctrl.update(_indexed(name, getattr(c, name)))
        for name in ("kp", "kd", "ki"):
            fmi_name = name if c.law == "pid" else f"ct.{name}"     # the FMU's gains per law (their units)
            ctrl.update(_indexed(fmi_name, [0.0 if k is None else k for k in getattr(c, name)]))
        ctrl.update(law=c.law, elbow=c.elbow, omega=c.omega, zeta=c.zeta, m_load_max=c.m_load_max,
                    feedforward=c.feedforward, anti_windup=c.anti_windup, singular_tol=c.singular_tol)
    ctrl.update({f"nominal.{k}": v for k, v in arm_defaults(c.nominal).items() if not k.startswith("tau_max")})
    prefix = _TRAJ_PREFIX[sc.trajectory_kind]
    traj = {"scenario": sc.trajectory_kind}
    traj.update({f"{prefix}.{f.name}": getattr(sc.trajectory, f.name) for f in fields(sc.trajectory)})
    return {"plant": plant, "controller": ctrl, "trajectory": traj}
