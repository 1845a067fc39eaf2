"""The payload-estimation tables of ``docs/model.md``: the estimators on exp2 with a payload at and off the
tip, and under measurement noise beside the joint PID (direct simulations, about half a minute).

``python -m study.payload_report`` prints both tables in markdown.

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`fmu_plant.plant`, :mod:`study.experiments`, numpy.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_plant.plant import ArmPlantCore
from study.experiments import replay_payload_estimate

__all__ = ["run_estimating", "estimation_rows", "noise_rows", "main"]

IV, COM = {"controller.estimator": "iv"}, {"controller.estimator": "iv", "controller.estimate_com": True}
ESTIMATION = (
    ("at the tip", "gradient", {}),
    ("at the tip", "iv", IV),
    ("at the tip", "iv, first moments", COM),
    ("0.1 m beyond the tip", "gradient", {"plant.load_com": (0.1, 0.0, 0.0)}),
    ("0.1 m beyond the tip", "iv, first moments", {"plant.load_com": (0.1, 0.0, 0.0), **COM}),
    ("(0.1, 0, 0.05) m", "iv, first moments", {"plant.load_com": (0.1, 0.0, 0.05), **COM}),
    ("0.1 m beyond, inertia (0.05, 0.2, 0.2) kg m²", "iv, first moments",
     {"plant.load_com": (0.1, 0.0, 0.0), "plant.load_inertia": (0.05, 0.2, 0.2), **COM}),
)
NOISE = {"plant.q_noise": 1e-4, "plant.qd_noise": 5e-2, "plant.noise_seed": 1}
NOISY = (
    ("task space, gradient estimator", {}),
    ("task space, iv estimator", IV),
    ("task space, iv estimator, `velocity_filter = 200`", {**IV, "controller.velocity_filter": 200.0}),
    ("task space, payload known exactly, `velocity_filter = 200`",
     {"controller.payload_estimation": False, "controller.nominal.m_load": 20.0, "controller.velocity_filter": 200.0}),
    ("joint PID (its defaults)", {"controller": "joint-pid"}),
)


def run_estimating(sc):
    """The direct loop of ``sc`` with the estimator's outputs: t, m_hat, com_hat (n x 3), |p - p_ref| (n)."""
    plant, ctrl = ArmPlantCore(sc.plant, q0=sc.q0), sc.make_controller()
    rows = []
    for n in range(sc.n_steps + 1):
        x = plant.x
        refs = sc.trajectory.evaluate(n * sc.h)
        out = ctrl.output(x[:3], x[3:], *refs)
        rows.append((n * sc.h, out.m_load_hat, *out.com_hat, np.linalg.norm(np.subtract(plant.tip()[0], refs[0]))))
        if n < sc.n_steps:
            ctrl.advance(sc.h, out.tau)
            plant.step(out.tau, sc.h)
    a = np.array(rows)
    return a[:, 0], a[:, 1], a[:, 2:5], a[:, 5]


def estimation_rows() -> list[str]:
    out = ["| payload | estimator | m̂ within 1 % from | at t ≥ 2.5 s: max \\|m̂ − m\\| | max \\|ĉ − c\\| | "
           "peak / final tip error |", "|---|---|---|---|---|---|"]
    for payload, est, ov in ESTIMATION:
        sc = build_scenario("exp2-estimation", "mass", ov)
        t, m, c, e = run_estimating(sc)
        bad = np.nonzero(np.abs(m - 20.0) > 0.2)[0]
        within = "never" if bad.size and bad[-1] == len(t) - 1 else f"{t[bad[-1] + 1] if bad.size else 0.0:.3f} s"
        after = t >= 2.5 - 1e-12
        dc = "–" if "first" not in est else f"{np.abs(c[after] - np.array(sc.plant.load_com)).max() * 1e3:.2g} mm"
        out.append(f"| {payload} | {est} | {within} | {np.abs(m[after] - 20.0).max():.2g} kg | {dc} | "
                   f"{e.max() * 1e3:.1f} mm / {e[-1] * 1e3:.2g} mm |")
    return out


def noise_rows() -> list[str]:
    out = ["| controller | mean m̂ over t ≥ 1 s (std) | tip error after 3 s: max / rms |", "|---|---|---|"]
    for label, ov in NOISY:
        sc = build_scenario("exp2-estimation", "mass", {**NOISE, **ov})
        r = simulate_direct(sc)
        t = r["time"]
        e = np.sqrt(sum((r[f"plant.p[{i}]"] - r[f"trajectory.p_ref[{i}]"]) ** 2 for i in range(1, len(sc.task) + 1)))
        late = e[t >= 3.0 - 1e-12]
        if getattr(sc.controller, "payload_estimation", False):
            m = replay_payload_estimate(sc, r)[t >= 1.0]
            mean = f"{m.mean():.3f} kg ({m.std():.2f})"
        else:
            mean = "–"
        out.append(f"| {label} | {mean} | {late.max() * 1e3:.2f} / {np.sqrt((late ** 2).mean()) * 1e3:.2f} mm |")
    return out


def main(argv=None) -> int:
    argparse.ArgumentParser(prog="python -m study.payload_report", description=__doc__.splitlines()[0]).parse_args(argv)
    print("\n".join(estimation_rows()))
    print()
    print("\n".join(noise_rows()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
