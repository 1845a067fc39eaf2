"""A scenario's parameters as FMU variable values, per instance (plant, controller, trajectory).

The values come from the units' parameter tables (:mod:`fmu_common.params`): the
same tables declare the FMUs' variables and turn their values back into the
cores' configurations, so a scenario and its FMUs cannot disagree. The SSP files
and the FMU master both take their values from here.

Imports: :mod:`arm_app.scenarios`, :mod:`fmu_controller.parameters`, :mod:`fmu_plant.parameters`,
:mod:`fmu_trajectory.parameters`.
"""
from __future__ import annotations

from dataclasses import replace

from fmu_controller.parameters import CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, joint_gain_values
from fmu_plant.parameters import PLANT_TABLE, PlantConfig
from fmu_trajectory.parameters import TRAJECTORY_TABLE, TrajectoryConfig

from .scenarios import Scenario

__all__ = ["fmu_parameters"]


def fmu_parameters(sc: Scenario) -> dict[str, dict]:
    """``{"plant": {...}, "controller": {...}, "trajectory": {...}}`` for ``sc``.

    Every parameter is given explicitly (also those equal to the FMU's start
    value), so that a file written from it does not depend on the FMU's defaults.
    """
    s = sc.sensor
    plant = PLANT_TABLE.values(PlantConfig(arm=sc.plant, q0=sc.q0, qd0=sc.qd0, substeps=sc.substeps, noise_seed=s.seed,
                                           q_noise=s.q_noise, qd_noise=s.qd_noise, q_resolution=s.q_resolution,
                                           qd_resolution=s.qd_resolution))
    c = sc.controller
    if sc.controller_kind == "task-space":
        ctrl = CONTROLLER_TABLE.values(c)
    else:
        ctrl = {**JOINT_CONTROLLER_TABLE.values(c), **joint_gain_values(c)}
    traj = TRAJECTORY_TABLE.values(replace(TrajectoryConfig(scenario=sc.trajectory_kind),
                                           **{"square" if sc.trajectory_kind == "exp1" else "lift": sc.trajectory}))
    return {"plant": plant, "controller": ctrl, "trajectory": traj}
