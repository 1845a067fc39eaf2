"""The arm's closed loop as names: its components, their connections, the result columns and the tip deviation.

May import: nothing of the project.
"""
from __future__ import annotations

import numpy as np

__all__ = ["COMPONENTS", "loop_connections", "COLUMNS", "deviation"]

# instance name -> FMU file stem
COMPONENTS = {"plant": "ArmPlant", "controller": "TaskSpaceController", "trajectory": "TaskTrajectory"}


def loop_connections() -> list[tuple[str, str, str, str]]:
    """``(start element, start connector, end element, end connector)`` of the closed loop."""
    conns = []
    for i in (1, 2, 3):
        conns.append(("plant", f"q[{i}]", "controller", f"q[{i}]"))
        conns.append(("plant", f"qd[{i}]", "controller", f"qd[{i}]"))
        conns.append(("controller", f"tau[{i}]", "plant", f"tau[{i}]"))
        for k in ("p_ref", "v_ref", "a_ref"):
            conns.append(("trajectory", f"{k}[{i}]", "controller", f"{k}[{i}]"))
    return conns


def _vec(inst, name):
    return [f"{inst}.{name}[{i}]" for i in (1, 2, 3)]


COLUMNS = tuple(["time"] + _vec("plant", "q") + _vec("plant", "qd") + _vec("plant", "p")
                + _vec("trajectory", "p_ref") + _vec("trajectory", "v_ref") + _vec("trajectory", "a_ref")
                + _vec("controller", "tau"))


def deviation(result) -> np.ndarray:
    """Tip deviation ``p - p_ref`` (N x 3) of a result with the :data:`COLUMNS`, m."""
    return np.column_stack([result[f"plant.p[{i}]"] - result[f"trajectory.p_ref[{i}]"] for i in (1, 2, 3)])
