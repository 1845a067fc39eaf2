"""The one-step delay of a Jacobi master on the lift of exp2-estimation: what the tip's z error after 2.5 s is
made of, and what a controller would need to remove it.

``python -m study.jacobi_delay`` prints the largest ``|dz|`` from 2.5 s to the end of the lift for the
zero-delay and Jacobi loops, the trajectory's ``a_lead = h``, and three analysis loops (a predicted state, a
reference preview, both); what they show: ``docs/model.md``.

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`fmu_plant.plant`, numpy.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_plant.plant import ArmPlantCore, rk4_step

__all__ = ["VARIANTS", "STEPS", "lift", "delayed_loop", "dz_after", "table", "main"]

VARIANTS = ("zero delay", "jacobi", "jacobi, a_lead = h", "predicted state", "reference preview", "both")
STEPS = (2e-3, 1e-3, 5e-4)
T_AFTER = 2.5     # s: the lift stops at 2.05 s


def lift(h: float = 1e-3):
    """exp2-estimation's lift with the 20 kg known exactly to the controller (no estimator) at step ``h``."""
    return build_scenario("exp2-estimation", "mass", {"controller.payload_estimation": False,
                                                      "controller.nominal.m_load": 20.0, "h": h})


def delayed_loop(sc, predict_state: bool = False, preview: bool = False) -> np.ndarray:
    """``|dz|`` (m) at every ``t_n`` of the Jacobi loop of ``sc``: over ``[t_n, t_{n+1}]`` the plant holds the
    law evaluated from what the controller had at ``t_{n-1}``, as :func:`arm_app.direct.simulate_direct` with
    ``delay=True`` (to the bit with neither option), except that

    * ``predict_state``: the state is the controller's prediction of ``x_n``, one RK4 step of its nominal
      model from ``x_{n-1}`` under the torque it held over ``[t_{n-1}, t_n]`` (saturated); without
      ``preview`` the reference is then extrapolated to ``t_n`` from ``(p, v, a)_ref`` at ``t_{n-1}``;
    * ``preview``: the reference is that of ``t_n`` (a trajectory unit that outputs it one step ahead).
    """
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps)
    nominal = sc.model(sc.controller.nominal)
    ctrl = sc.make_controller()
    h, n_steps = sc.h, sc.n_steps
    previous, dz = None, np.empty(n_steps + 1)
    for n in range(n_steps + 1):
        x = plant.x
        refs = sc.trajectory.evaluate(n * h)
        tau = ctrl.output(x[:3], x[3:], *refs).tau        # the controller's state advances on the current error
        if previous is not None:
            x_old, (p, v, a), tau_old = previous
            xs = rk4_step(nominal, x_old, nominal.saturate(tau_old), h, sc.substeps) if predict_state else x_old
            if preview:
                rs = refs
            elif predict_state:
                rs = (tuple(pi + h * vi + 0.5 * h * h * ai for pi, vi, ai in zip(p, v, a)),
                      tuple(vi + h * ai for vi, ai in zip(v, a)), a)
            else:
                rs = (p, v, a)
            tau = ctrl.evaluate(xs[:3], xs[3:], *rs).tau
        dz[n] = abs(plant.tip()[0][2] - refs[0][2])
        if n == n_steps:
            break
        previous = (x, refs, tau)
        ctrl.advance(h, tau)
        plant.step(tau, h)
    return dz


def dz_after(sc, dz) -> float:
    """The largest ``|dz|`` (mm) from :data:`T_AFTER` to the end."""
    t = np.arange(sc.n_steps + 1) * sc.h
    return float(dz[t >= T_AFTER - 1e-12].max() * 1e3)


def variant(sc, name: str) -> np.ndarray:
    """``|dz|`` (m) of variant ``name`` (:data:`VARIANTS`) of ``sc``."""
    if name in ("zero delay", "jacobi", "jacobi, a_lead = h"):
        if name == "jacobi, a_lead = h":
            sc = replace(sc, trajectory=replace(sc.trajectory, a_lead=sc.h))
        r = simulate_direct(sc, delay=name != "zero delay")
        return np.abs(r["plant.p[3]"] - r["trajectory.p_ref[3]"])
    return delayed_loop(sc, predict_state=name in ("predicted state", "both"),
                        preview=name in ("reference preview", "both"))


def table(steps=STEPS) -> dict:
    """``{(h, variant): max |dz| after 2.5 s, mm}``."""
    return {(h, v): dz_after(lift(h), variant(lift(h), v)) for h in steps for v in VARIANTS}


def main(argv=None) -> int:
    argparse.ArgumentParser(prog="python -m study.jacobi_delay", description=__doc__.splitlines()[0]).parse_args(argv)
    res = table()
    print("| h | " + " | ".join(VARIANTS) + " |")
    print("|---|" + "---|" * len(VARIANTS))
    for h in STEPS:
        print(f"| {h * 1e3:g} ms | " + " | ".join(f"{res[h, v]:.3g} mm" for v in VARIANTS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
