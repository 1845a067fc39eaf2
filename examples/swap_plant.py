"""The same closed loop with the plant replaced: Pinocchio's dynamics instead of the hand-derived model.

PinocchioArmPlant.fmu has ArmPlant's interface (parameters, inputs, outputs) and
integrates ``pinocchio.aba`` on a URDF generated from the same parameters, so
the loop is rebuilt by changing one unit's FMU file. The two runs should agree
to round-off: two independent derivations of one arm.

Run: ``python examples/swap_plant.py`` (needs the ``pin`` package)
"""
from __future__ import annotations

import numpy as np
from closed_loop import closed_loop

from arm_app.build import ensure_built
from cosim.master import CoSimulation

RECORD = [f"plant.p[{i}]" for i in (1, 2, 3)] + [f"controller.tau[{i}]" for i in (1, 2, 3)]


def main() -> float:
    fmus = ensure_built()
    ours = closed_loop(fmus)
    theirs = ours.replace_unit("plant", fmu=fmus["PinocchioArmPlant"])
    a = CoSimulation(ours, h=1e-3, record=RECORD).run(t_end=4.0)
    b = CoSimulation(theirs, h=1e-3, record=RECORD).run(t_end=4.0)
    tip = max(np.abs(a[f"plant.p[{i}]"] - b[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
    tau = max(np.abs(a[f"controller.tau[{i}]"] - b[f"controller.tau[{i}]"]).max() for i in (1, 2, 3))
    print(f"ArmPlant vs PinocchioArmPlant over exp2: tip {tip:.1e} m, commanded torque {tau:.1e} N m apart")
    return tip


if __name__ == "__main__":
    main()
