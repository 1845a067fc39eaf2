"""The paper's Section 4 end to end: run every experiment, measure, write CSV, figures, summary.

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`arm_app.wiring`, :mod:`cosim.results`,
:mod:`fmu_controller.controller`, :mod:`fmu_controller.payload_estimator`, :mod:`fmu_plant.plant`,
:mod:`study.analysis`, numpy.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fmu_common.files import atomic_write
from fmu_controller.controller import integral_gain_rule, lqr_gains
from fmu_controller.payload_estimator import EstimatorSettings, PayloadCompensated, PayloadEstimator
from fmu_plant.plant import ArmPlantCore

from arm_app.direct import simulate_direct
from cosim.results import write_csv
from arm_app.scenarios import Scenario, build_scenario
from arm_app.wiring import vector_columns

from .analysis import exp1_metrics, exp2_metrics, linearised_poles, pole_table

__all__ = ["computed_torque_with_estimate", "estimation_metrics", "replay_payload_estimate", "run_all",
           "simulate_payload_step", "summarize", "write_summary", "PAYLOAD_STEP"]

EXP2_KEYS = ("exp2", "exp2-integral", "exp2-integral-rule", "exp2-elbow-down", "exp2-estimation",
             "exp2-estimation-rule")
PAYLOAD_STEP = (3.0, 0.0, 30.0, 5.0)   # the load changes at 3 s to 0 kg (let go) or 30 kg; runs of 5 s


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
    q, qd, tau = (np.column_stack([result[c] for c in vector_columns(result, name)])
                  for name in ("plant.q", "plant.qd", "controller.tau"))
    for n in range(len(result) - 1):
        est.update(tuple(map(float, q[n])), tuple(map(float, qd[n])), est.applied(tau[n]), sc.h)
        m[n + 1] = est.m_hat
    return m


def simulate_payload_step(sc, t_step: float, m_after: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sc`` with the plant's payload changed to ``m_after`` kg at ``t_step`` (picked up or let go).

    Returns ``(t, deviation p - p_ref (N x m, m the task axes), payload estimate (kg))`` at ``t = n h``.
    """
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps)
    ctrl, n_step = sc.make_controller(), int(round(t_step / sc.h))
    t = np.arange(sc.n_steps + 1) * sc.h
    n_q = len(sc.q0)                # joints: the plant's state is q (n_q), then qd (n_q)
    dev, m_hat = np.empty((t.size, len(sc.trajectory.evaluate(0.0)[0]))), np.empty(t.size)
    for n, tn in enumerate(t):
        if n == n_step:
            plant = ArmPlantCore(replace(sc.plant, m_load=m_after), q0=plant.x[:n_q], qd0=plant.x[n_q:],
                                 integrator=sc.integrator, substeps=sc.substeps)
        out = ctrl.output(plant.x[:n_q], plant.x[n_q:], *sc.trajectory.evaluate(tn))
        dev[n], m_hat[n] = out.e, out.m_load_hat
        if n < sc.n_steps:
            ctrl.advance(sc.h)
            plant.step(out.tau, sc.h)
    return t, dev, m_hat


def run_all(out: Path | None = None, overrides: dict | None = None, simulate=simulate_direct):
    """Run exp1, exp2 (both payload models) and exp2-integral (both, and with the K_I rule).

    Returns ``(scenarios, results)``: nested dicts keyed by scenario and payload model.
    ``simulate`` maps a :class:`~arm_app.scenarios.Scenario` to a result array.
    """
    ov = dict(overrides or {})
    scenarios = {
        "exp1": build_scenario("exp1", "mass", ov),
        "exp2": {p: build_scenario("exp2", p, ov) for p in ("weight", "mass")},
        "exp2-integral": {p: build_scenario("exp2-integral", p, ov) for p in ("weight", "mass")},
        "exp2-integral-rule": {"mass": build_scenario("exp2-integral", "mass",
                                                      {**ov, "controller.K_I[3]": None})},
        "exp2-elbow-down": {"mass": build_scenario("exp2", "mass", {**ov, "elbow": "down"})},
        "exp2-estimation": {"mass": build_scenario("exp2-estimation", "mass", ov)},
        "exp2-estimation-rule": {"mass": build_scenario("exp2-estimation", "mass",
                                                        {**ov, "controller.integral[3]": True})},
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
        for key in EXP2_KEYS:
            for p, r in results[key].items():
                write_csv(out / f"{key}-{p}.csv", r)
    return scenarios, results


def estimation_metrics(sc, result: np.ndarray, settle_from: float = 2.5) -> dict:
    """The payload estimate's accuracy and the lift's deviation with estimation on.

    ``t_within_1pct``: from when on ``|m_hat - m_L| <= 1 % m_L``; ``m_hat_at_stop`` at the
    reference's stop; the largest ``|z - z_ref|`` over the run and after ``settle_from``.
    """
    t = result["time"]
    m = replay_payload_estimate(sc, result)
    m_L = sc.plant.m_load
    outside = np.nonzero(np.abs(m - m_L) > 0.01 * m_L)[0]
    dz = result["plant.p[3]"] - result["trajectory.p_ref[3]"]
    stop = sc.trajectory.t_end_motion
    return {"m_hat_at_stop": float(m[np.searchsorted(t, stop - 1e-12)]), "m_hat_end": float(m[-1]),
            "t_within_1pct": float(t[outside[-1] + 1]) if outside.size else 0.0,
            "z_dev_peak_mm": float(np.abs(dz).max() * 1e3), "settle_from": settle_from,
            "z_dev_max_after_mm": float(np.abs(dz[t >= settle_from - 1e-12]).max() * 1e3),
            "z_dev_end_mm": float(dz[-1] * 1e3), "tau2_peak": float(np.abs(result["controller.tau[2]"]).max())}


def payload_step_metrics(sc) -> dict:
    """:func:`simulate_payload_step` of ``sc`` (exp2-estimation) for both steps of :data:`PAYLOAD_STEP`.

    A direct simulation: the plant FMU's payload is a fixed parameter, so a payload that
    changes mid-run is not a co-simulation scenario.
    """
    t_step, *after, t_end = PAYLOAD_STEP
    sc = replace(sc, t_end=t_end)
    out = {}
    for m_after in after:
        t, dev, m = simulate_payload_step(sc, t_step, m_after)
        outside = np.nonzero(np.abs(m - m_after) > 0.2)[0]      # 1 % of the lifted 20 kg
        later = t > t_step
        out[f"{m_after:g}"] = {"t_within_0.2kg": float(t[outside[-1] + 1] - t_step),
                               "z_dev_peak_after_mm": float(np.abs(dev[later, 2]).max() * 1e3),
                               "z_dev_end_mm": float(dev[-1, 2] * 1e3)}
    return out


def summarize(scenarios, results) -> dict:
    """All figures of merit, with the paper's values beside ours."""
    s = {"exp1": exp1_metrics(scenarios["exp1"], results["exp1"])}
    for key in EXP2_KEYS:
        s[key] = {p: exp2_metrics(scenarios[key][p], r) for p, r in results[key].items()}
    est = {k: estimation_metrics(scenarios[k]["mass"], results[k]["mass"])
           for k in ("exp2-estimation", "exp2-estimation-rule")}
    rule = exp2_metrics(scenarios["exp2-integral-rule"]["mass"], results["exp2-integral-rule"]["mass"], 2.5)
    est["integral-rule"] = {k: rule[k] for k in ("z_dev_peak_mm", "z_dev_max_after_mm", "z_dev_end_mm")}
    est["step"] = payload_step_metrics(scenarios["exp2-estimation"]["mass"])
    s["estimation"] = est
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


def _estimation_rows(est: dict) -> list[tuple]:
    e, both, rule = est["exp2-estimation"], est["exp2-estimation-rule"], est["integral-rule"]
    lo, hi = (est["step"][k] for k in ("0", "30"))
    return [
        ("exp2-estimation (payload estimate, no integral), mass: estimate at the stop (2.05 s); within 1 % from",
         "(suggested in §4)", f"{_f(e['m_hat_at_stop'], 3)} kg; t = {_f(e['t_within_1pct'], 3)} s"),
        ("exp2-estimation, mass: largest abs(z dev.) during the lift / for t >= 2.5 s / at 4 s", "-",
         f"{_f(e['z_dev_peak_mm'])} / {e['z_dev_max_after_mm']:.2g} / {e['z_dev_end_mm']:.2g} mm"),
        ("same, with the K_I rule in z as well", "-",
         f"{_f(both['z_dev_peak_mm'])} / {_f(both['z_dev_max_after_mm'], 3)} / {_f(both['z_dev_end_mm'], 3)} mm"),
        ("K_I rule alone (exp2-integral-rule), for comparison", "-",
         f"{_f(rule['z_dev_peak_mm'])} / {_f(rule['z_dev_max_after_mm'])} / {_f(rule['z_dev_end_mm'], 2)} mm"),
        ("exp2-estimation, the load let go (20 -> 0 kg) / 10 kg more (-> 30 kg) at 3 s: estimate within 0.2 kg "
         "after; largest abs(z dev.) after the step", "-",
         f"{_f(lo['t_within_0.2kg'], 3)} / {_f(hi['t_within_0.2kg'], 3)} s; "
         f"{_f(lo['z_dev_peak_after_mm'])} / {_f(hi['z_dev_peak_after_mm'])} mm"),
    ]


def write_summary(summary: dict, out: Path) -> Path:
    """``summary.md`` (tables, paper beside ours) and ``summary.json`` (every number)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "summary.json", lambda tmp: tmp.write_text(json.dumps(summary, indent=2)))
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
        (f"exp2-integral (K_I rule = {summary['gains']['K_I_rule']:.1f}), payload mass: z dev. at t = 4 s", "-",
         f"{_f(rule['mass']['z_dev_end_mm'], 2)} mm"),
        ("exp2 with the elbow below the shoulder-tip line: z dev. at the end", "-",
         f"{_f(-down['mass']['z_dev_end_mm'])} mm below, tau2 peak {_f(down['mass']['tau2_max_first_acc'])} N m"),
        *_estimation_rows(summary["estimation"]),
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
    lines += [f"Gains: g_pos = {g['g_pos']:.4f}, g_vel = {g['g_vel']:.4f}, "
              f"K_I rule g^2/(5 g_vel) = {g['K_I_rule']:.4f}.", ""]
    path = out / "summary.md"
    atomic_write(path, lambda tmp: tmp.write_text("\n".join(lines)))
    return path


def render_summary(summary: dict) -> str:
    """The markdown of :func:`write_summary` without its title line (no files)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        return write_summary(summary, Path(d)).read_text().split("\n", 2)[2]


@dataclass(frozen=True)
class _EstimatingScenario(Scenario):
    """A scenario whose (joint-space) controller gets the payload estimator of the task-space one."""

    def make_controller(self):
        ctrl = super().make_controller()
        lam = self.controller.omega              # the joint loop's natural frequency, as the rule for eq. 7
        settings = EstimatorSettings(lam, 5.0 * lam, 0.0, 0.0, 100.0)
        return PayloadCompensated(ctrl, PayloadEstimator(self.controller.nominal, settings, self.controller.tau_max))


def computed_torque_with_estimate(name: str = "exp2", payload: str = "mass", overrides: dict | None = None):
    """Scenario ``name`` with joint-space computed torque plus the task-space controller's payload
    estimator (:class:`~fmu_controller.payload_estimator.PayloadCompensated`), for
    :func:`arm_app.direct.simulate_direct` only: no FMU holds this pair, so it is no ``controller`` value
    of a sweep. ``overrides`` as ``--set`` (its ``controller`` is replaced)."""
    sc = build_scenario(name, payload, {**(overrides or {}), "controller": "computed-torque"})
    return _EstimatingScenario(**{f: getattr(sc, f) for f in sc.__dataclass_fields__})
