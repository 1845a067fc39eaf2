"""A small parameter study through the FMUs: how the lift's deviation grows with the unknown payload.

Each run sets the plant FMU's payload and nothing else; the controller keeps its
nominal model without payload (the paper's experiment 2), so the tip sags by
more the heavier the load: the paper's motivation for integral action.

Run: ``python examples/payload_study.py``
"""
from __future__ import annotations

import numpy as np
from closed_loop import closed_loop

from arm_app.build import ensure_built
from cosim.master import CoSimulation

PAYLOADS = (0.0, 10.0, 20.0, 30.0)   # kg


def main() -> dict:
    fmus = ensure_built()
    rows = {}
    print(f"{'payload [kg]':>12}{'largest |z dev| [mm]':>22}{'end z dev [mm]':>16}{'peak |tau2| [N m]':>19}")
    for m in PAYLOADS:
        system = closed_loop(fmus, m_load=m)
        r = CoSimulation(system, h=1e-3, record=["plant.p[3]", "trajectory.p_ref[3]", "controller.tau[2]"]
                         ).run(t_end=4.0)
        dz = r["plant.p[3]"] - r["trajectory.p_ref[3]"]
        rows[m] = (np.abs(dz).max(), dz[-1], np.abs(r["controller.tau[2]"]).max())
        print(f"{m:>12.1f}{rows[m][0] * 1e3:>22.1f}{rows[m][1] * 1e3:>16.1f}{rows[m][2]:>19.0f}")
    return rows


if __name__ == "__main__":
    main()
