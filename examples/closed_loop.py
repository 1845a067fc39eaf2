"""The closed loop built by hand from the three FMUs, stepped by the FMPy master.

The arm (ArmPlant.fmu), the task-space controller (TaskSpaceController.fmu) and
the reference (TaskTrajectory.fmu) are connected here one variable at a time,
as in any co-simulation tool; the run is experiment 2 of the paper (a 1 m lift
of an unknown 20 kg payload), checked against the direct simulation.

Run: ``python examples/closed_loop.py``
"""
from __future__ import annotations

import numpy as np

from arm_app.build import ensure_built
from arm_app.direct import simulate_direct
from cosim.master import CoSimulation, Connection, System, Unit
from arm_app.scenarios import build_scenario


def closed_loop(fmus: dict, m_load: float = 20.0) -> System:
    """Plant, controller and trajectory with the 18 connections of the loop."""
    plant = Unit("plant", fmus["ArmPlant"], {"m_load": m_load})
    controller = Unit("controller", fmus["TaskSpaceController"], {"feedforward": True})
    trajectory = Unit("trajectory", fmus["TaskTrajectory"], {"scenario": 2})     # 2: exp2, the lift
    connections = []
    for i in (1, 2, 3):
        connections += [Connection("plant", f"q[{i}]", "controller", f"q[{i}]"),
                        Connection("plant", f"qd[{i}]", "controller", f"qd[{i}]"),
                        Connection("controller", f"tau[{i}]", "plant", f"tau[{i}]")]
        connections += [Connection("trajectory", f"{k}[{i}]", "controller", f"{k}[{i}]")
                        for k in ("p_ref", "v_ref", "a_ref")]
    return System((plant, controller, trajectory), tuple(connections))


def main() -> float:
    system = closed_loop(ensure_built())
    record = ["plant.p[3]", "trajectory.p_ref[3]", "controller.tau[2]"]
    result = CoSimulation(system, h=1e-3, algorithm="gauss-seidel", record=record).run(t_end=4.0)
    z_dev = result["plant.p[3]"] - result["trajectory.p_ref[3]"]
    worst = np.abs(z_dev).argmax()
    print(f"largest z deviation {abs(z_dev[worst]) * 1e3:.1f} mm, at t = {result['time'][worst]:.3f} s")
    print(f"largest commanded shoulder torque {np.abs(result['controller.tau[2]']).max():.0f} N m")
    direct = simulate_direct(build_scenario("exp2", "mass"))
    diff = np.abs(result["plant.p[3]"] - direct["plant.p[3]"]).max()
    print(f"co-simulation - direct simulation: {diff:.1e} m")
    return diff


if __name__ == "__main__":
    main()
