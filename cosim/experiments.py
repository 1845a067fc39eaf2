"""The paper's Section 4 end to end: run every experiment, measure, write CSV, figures, summary."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from fmu_controller.controller import integral_gain_rule, lqr_gains
from fmu_plant.plant import ArmPlantCore

from .analysis import exp1_metrics, exp2_metrics, linearised_poles, pole_table
from .direct import simulate_direct, write_csv
from .scenarios import build_scenario

__all__ = ["run_all", "summarize", "write_summary", "replay_payload_estimate", "simulate_payload_step"]


def replay_payload_estimate(sc, result: np.ndarray) -> np.ndarray:
    """The controller's payload estimate at each row of a (direct or Gauss-Seidel) result, kg.

    The estimator is a function of the recorded joint states and commanded torques
    alone, so replaying it over ``result`` gives the estimate each torque was
    computed with, to the bit.
    """
    est = sc.make_controller().estimator
    if est is None:
        raise ValueError(f"scenario {sc.name!r} has no payload estimation (controller.payload_estimation)")
    m = np.empty(len(result))
    m[0] = est.m_hat
    q = np.column_stack([result[f"plant.q[{i}]"] for i in (1, 2, 3)])
    qd = np.column_stack([result[f"plant.qd[{i}]"] for i in (1, 2, 3)])
    tau = np.column_stack([result[f"controller.tau[{i}]"] for i in (1, 2, 3)])
    for n in range(len(result) - 1):
        est.update(tuple(map(float, q[n])), tuple(map(float, qd[n])), est.applied(tau[n]), sc.h)
        m[n + 1] = est.m_hat
    return m


def simulate_payload_step(sc, t_step: float, m_after: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sc`` with the plant's payload changed to ``m_after`` kg at ``t_step`` (picked up or let go).

    Returns ``(t, deviation p - p_ref (N x 3, m), payload estimate (kg))`` at ``t = n h``.
    """
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps)
    ctrl, n_step = sc.make_controller(), int(round(t_step / sc.h))
    t = np.arange(sc.n_steps + 1) * sc.h
    dev, m_hat = np.empty((t.size, 3)), np.empty(t.size)
    for n, tn in enumerate(t):
        if n == n_step:
            plant = ArmPlantCore(replace(sc.plant, m_load=m_after), q0=plant.x[:3], qd0=plant.x[3:],
                                 integrator=sc.integrator, substeps=sc.substeps)
        out = ctrl.output(plant.x[:3], plant.x[3:], *sc.trajectory.evaluate(tn))
        dev[n], m_hat[n] = out.e, out.m_load_hat
        if n < sc.n_steps:
            ctrl.advance(sc.h)
            plant.step(out.tau, sc.h)
    return t, dev, m_hat


def run_all(out: Path | None = None, overrides: dict | None = None, simulate=simulate_direct):
    """Run exp1, exp2 (both payload models) and exp2-integral (both, and with the K_I rule).

    Returns ``(scenarios, results)``: nested dicts keyed by scenario and payload model.
    ``simulate`` maps a :class:`~cosim.scenarios.Scenario` to a result array.
    """
    ov = dict(overrides or {})
    scenarios = {
        "exp1": build_scenario("exp1", "mass", ov),
        "exp2": {p: build_scenario("exp2", p, ov) for p in ("weight", "mass")},
        "exp2-integral": {p: build_scenario("exp2-integral", p, ov) for p in ("weight", "mass")},
        "exp2-integral-rule": {"mass": build_scenario("exp2-integral", "mass",
                                                      {**ov, "controller.K_I[3]": None})},
        "exp2-elbow-down": {"mass": build_scenario("exp2", "mass", {**ov, "elbow": "down"})},
    }
    results = {}
    for key, val in scenarios.items():
        if isinstance(val, dict):
            results[key] = {p: simulate(sc) for p, sc in val.items()}
        else:
            results[key] = simulate(val)
    if out is not None:
        out = Path(out)
        write_csv(out / "exp1.csv", results["exp1"])
        for key in ("exp2", "exp2-integral", "exp2-integral-rule", "exp2-elbow-down"):
            for p, r in results[key].items():
                write_csv(out / f"{key}-{p}.csv", r)
    return scenarios, results


def summarize(scenarios, results) -> dict:
    """All figures of merit, with the paper's values beside ours."""
    s = {"exp1": exp1_metrics(scenarios["exp1"], results["exp1"])}
    for key in ("exp2", "exp2-integral", "exp2-integral-rule", "exp2-elbow-down"):
        s[key] = {p: exp2_metrics(scenarios[key][p], r) for p, r in results[key].items()}
    poles = {}
    for label, sc in (("K_I=-350, payload mass", scenarios["exp2-integral"]["mass"]),
                      ("K_I=-350, payload weight", scenarios["exp2-integral"]["weight"]),
                      ("K_I rule, payload mass", scenarios["exp2-integral-rule"]["mass"])):
        rep = linearised_poles(sc)
        poles[label] = dict(K_I=sc.controller.gains()[2].K_I, gamma_zz=float(rep.gamma[2, 2]),
                            zeta_min=rep.zeta_min, poles=pole_table(rep),
                            axis_poles=[[float(p.real), float(p.imag)] for p in rep.axis_poles])
    s["poles"] = poles
    g1, g2 = lqr_gains(0.01, float("inf"), 1.0)
    s["gains"] = dict(g_pos=g1, g_vel=g2, K_I_rule=integral_gain_rule(g1, g2))
    return s


def _f(v, nd=1):
    return f"{v:.{nd}f}"


def write_summary(summary: dict, out: Path) -> Path:
    """``summary.md`` (tables, paper beside ours) and ``summary.json`` (every number)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    e1 = summary["exp1"]
    e2, e2i, rule, down = (summary[k] for k in ("exp2", "exp2-integral", "exp2-integral-rule", "exp2-elbow-down"))
    cp, aw = e1["corner_peak_mm"], e1["away_max_mm"]
    rows = [
        ("exp1: deviation at the corners, y / z", "about 20 mm", f"{_f(cp[1])} / {_f(cp[2])} mm"),
        ("exp1: deviation at the corners, x", "(< 2 mm)", f"{_f(cp[0], 3)} mm"),
        ("exp1: deviation > 0.5 s after start/corners, x / y / z", "< 2 mm",
         f"{_f(aw[0], 3)} / {_f(aw[1], 2)} / {_f(aw[2], 2)} mm"),
        ("exp2, no integral: z deviation at the end (t = 4 s), payload mass", "300 mm",
         f"{_f(-e2['mass']['z_dev_end_mm'])} mm below"),
        ("exp2, no integral: same, payload weight only", "300 mm", f"{_f(-e2['weight']['z_dev_end_mm'])} mm below"),
        ("exp2: peak commanded tau2 in the first 0.05 s (limit 500 N m)", "saturates",
         f"{_f(e2['mass']['tau2_max_first_acc'])} N m"),
        ("exp2-integral (K_I = -350), payload weight: max abs(z dev.) for t >= 3 s", "very good",
         f"{_f(e2i['weight']['z_dev_max_after_mm'], 3)} mm"),
        ("exp2-integral (K_I = -350), payload mass: max abs(z dev.) for t >= 3 s", "very good",
         f"{_f(e2i['mass']['z_dev_max_after_mm'])} mm (weakly damped oscillation)"),
        ("exp2-integral (K_I rule = %.1f), payload mass: z dev. at t = 4 s" % summary["gains"]["K_I_rule"], "-",
         f"{_f(rule['mass']['z_dev_end_mm'], 2)} mm"),
        ("exp2 with the elbow below the shoulder-tip line: z dev. at the end", "-",
         f"{_f(-down['mass']['z_dev_end_mm'])} mm below, tau2 peak {_f(down['mass']['tau2_max_first_acc'])} N m"),
    ]
    lines = ["# Section 4 reproduced: the paper beside this run", "",
             "| quantity | paper | this run |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    lines += ["", "## Closed-loop poles at the end pose of the lift (linearised continuous loop)", ""]
    for label, p in summary["poles"].items():
        lines.append(f"**{label}** (K_I = {p['K_I']:.1f}, true/assumed task gain in z "
                     f"Gamma_zz = {p['gamma_zz']:.4f}, smallest relative damping {p['zeta_min']:.4f})")
        lines.append("")
        lines.append("| real | imag | zeta |")
        lines.append("|---|---|---|")
        lines += [f"| {re:.4f} | {im:.4f} | {z:.4f} |" for re, im, z in p["poles"]]
        lines.append("")
    g = summary["gains"]
    lines += [f"Gains: g_pos = {g['g_pos']:.4f}, g_vel = {g['g_vel']:.4f}, K_I rule g^2/(5 g_vel) = {g['K_I_rule']:.4f}.", ""]
    path = out / "summary.md"
    path.write_text("\n".join(lines))
    return path


def render_summary(summary: dict) -> str:
    """The markdown of :func:`write_summary` without its title line (no files)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        return write_summary(summary, Path(d)).read_text().split("\n", 2)[2]
