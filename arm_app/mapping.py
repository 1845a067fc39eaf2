"""A scenario's parameters as FMU variable values, per instance (plant, controller, trajectory).

The values come from the units' parameter tables (:mod:`fmu_common.params`): the
same tables declare the FMUs' variables and turn their values back into the
cores' configurations, so a scenario and its FMUs cannot disagree. The SSP files
and the FMU master both take their values from here.

A described arm's scenario (its plant a :class:`~fmu_plant.chain.ChainDescription`) maps through the arm's tables
(:func:`~fmu_plant.parameters.chain_plant_table`, :func:`~fmu_controller.parameters.described_controller_table`).

Imports: :mod:`arm_app.scenarios`, :mod:`fmu_controller.parameters`, :mod:`fmu_plant.parameters`,
:mod:`fmu_trajectory.parameters`.
"""
from __future__ import annotations

from dataclasses import fields, replace

from fmu_controller.parameters import (CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, described_controller_config,
                                       described_controller_table, joint_gain_values)
from fmu_plant.parameters import PLANT_TABLE, PlantConfig, chain_params_type, chain_plant_table
from fmu_trajectory.parameters import TRAJECTORY_TABLE, TrajectoryConfig

from .scenarios import Scenario

__all__ = ["fmu_parameters"]


def fmu_parameters(sc: Scenario) -> dict[str, dict]:
    """``{"plant": {...}, "controller": {...}, "trajectory": {...}}`` for ``sc``.

    Every parameter is given explicitly (also those equal to the FMU's start
    value), so that a file written from it does not depend on the FMU's defaults.
    """
    s = sc.sensor
    sensor = dict(noise_seed=s.seed, q_noise=s.q_noise, qd_noise=s.qd_noise, q_resolution=s.q_resolution,
                  qd_resolution=s.qd_resolution)
    c = sc.controller
    if sc.arm is not None:          # a described arm: its flat parameters (chain_params_type) in its tables
        table = chain_plant_table(sc.plant)
        plant = table.values(table.config_type(arm=chain_params_type(sc.plant)(), q0=sc.q0, qd0=sc.qd0,
                                               substeps=sc.substeps, **sensor))
        described = described_controller_config(sc.plant)(
            **{f.name: getattr(c, f.name) for f in fields(c) if f.init and f.name != "nominal"},
            nominal=chain_params_type(c.nominal)())
        ctrl = described_controller_table(sc.plant).values(described)
    else:
        plant = PLANT_TABLE.values(PlantConfig(arm=sc.plant, q0=sc.q0, qd0=sc.qd0, substeps=sc.substeps, **sensor))
        if sc.controller_kind == "task-space":
            ctrl = CONTROLLER_TABLE.values(c)
        else:
            ctrl = {**JOINT_CONTROLLER_TABLE.values(c), **joint_gain_values(c)}
    traj = TRAJECTORY_TABLE.values(replace(TrajectoryConfig(scenario=sc.trajectory_kind),
                                           **{"square" if sc.trajectory_kind == "exp1" else "lift": sc.trajectory}))
    return {"plant": plant, "controller": ctrl, "trajectory": traj}
