"""Task-space control against the joint-space baselines of the paper's introduction.

``python -m cosim compare --out DIR [--update-docs docs]`` runs exp1, exp2 and
exp2-integral for the three controllers, the robustness sweep (payload mass x
error of the nominal link inertias) in parallel worker processes, and writes
the tables, the figures and (with ``--update-docs``) ``docs/comparison.md``.
"""
from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from fmu_plant.arm import ArmModel, ArmParams

from cosim.direct import simulate_direct
from cosim.results import write_csv
from cosim.scenarios import CONTROLLERS, build_scenario

from .analysis import deviation, exp1_metrics

__all__ = ["run_comparison", "robustness_case", "sweep", "comparison_markdown", "PAYLOADS", "INERTIA_ERRORS"]

PAYLOADS = (0.0, 7.5, 15.0, 22.5, 30.0)           # kg
INERTIA_ERRORS = (-0.30, -0.15, 0.0, 0.15, 0.30)   # relative error of the nominal links' masses and inertias
SETTLE_BAND = 2e-3                                  # m


def _settling_time(t, dz, band=SETTLE_BAND):
    """The last time |dz| leaves the band (NaN if it never enters it for good)."""
    outside = np.nonzero(np.abs(dz) > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return math.nan
    return float(t[outside[-1] + 1])


def metrics(sc, r) -> dict:
    t = r["time"]
    dev = deviation(r)
    out = dict(max_mm=(np.abs(dev).max(axis=0) * 1e3).tolist(),
               rms_mm=(np.sqrt((dev ** 2).mean(axis=0)) * 1e3).tolist(),
               tau_peak=[float(np.abs(r[f"controller.tau[{i}]"]).max()) for i in (1, 2, 3)])
    if sc.trajectory_kind == "exp1":
        out["corner_peak_mm"] = exp1_metrics(sc, r)["corner_peak_mm"]
    else:
        end = sc.trajectory.t_end_motion
        out["z_end_mm"] = float(dev[-1, 2] * 1e3)
        out["settle_s"] = _settling_time(t[t >= end] - end, dev[t >= end, 2])
    return out


def run_comparison(out: Path | None = None) -> dict:
    """Every scenario with every controller (direct simulation); CSV files into ``out``."""
    results = {}
    for name in ("exp1", "exp2", "exp2-integral"):
        for kind in CONTROLLERS:
            sc = build_scenario(name, "mass", {"controller": kind})
            r = simulate_direct(sc)
            results[name, kind] = (sc, r, metrics(sc, r))
            if out is not None:
                write_csv(Path(out) / f"compare-{name}-{kind}.csv", r)
    return results


def _scaled(nominal: ArmParams, err: float) -> ArmParams:
    s = 1.0 + err
    return replace(nominal, m2=nominal.m2 * s, m3=nominal.m3 * s,
                   I2=tuple(v * s for v in nominal.I2), I3=tuple(v * s for v in nominal.I3))


def robustness_case(args) -> tuple:
    """One sweep case (a top-level function, for worker processes): the largest tip deviation, mm.

    exp2-integral with a payload of ``m_load`` kg (a physical mass) that no
    controller knows of, and a nominal model whose links' masses and inertias are
    off by ``err``. The PID has no model: only its worst-case tuning uses the
    nominal links.
    """
    kind, m_load, err = args
    base = build_scenario("exp2-integral", "mass", {"controller": kind, "plant.m_load": m_load})
    sc = replace(base, controller=replace(base.controller, nominal=_scaled(base.controller.nominal, err)))
    try:
        r = simulate_direct(sc)
        dev = np.linalg.norm(deviation(r), axis=1)
        return kind, m_load, err, float(dev.max() * 1e3), float(dev[r["time"] >= 3.0].max() * 1e3)
    except (FloatingPointError, ValueError) as exc:      # a diverging case is a result, not a crash
        return kind, m_load, err, math.inf, math.inf, str(exc)


def sweep(workers: int | None = None, progress: bool = True) -> list[tuple]:
    """All cases of the sweep, in parallel worker processes (with a progress bar on a terminal)."""
    cases = [(k, m, e) for k in CONTROLLERS for m in PAYLOADS for e in INERTIA_ERRORS]
    workers = workers or min(len(cases), os.cpu_count() or 1)
    show = progress and sys.stderr.isatty() and not os.environ.get("CI")
    results, t0 = [], time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for i, res in enumerate(pool.map(robustness_case, cases, chunksize=2), start=1):
            results.append(res)
            if show:
                n = int(30 * i / len(cases))
                sys.stderr.write(f"\rsweep [{'#' * n}{'.' * (30 - n)}] {i}/{len(cases)} "
                                 f"{time.perf_counter() - t0:5.1f} s")
                sys.stderr.flush()
    if show:
        sys.stderr.write("\n")
    return results


def straight_line_vs_joint_interpolation(n: int = 41):
    """Fig. 6's point: the tip path of a straight task-space line, and of linear joint interpolation.

    The line is the lift of exp2, (0.8, 0, 0.6) -> (0.8, 0, 1.6), elbow up.
    Returns ``(s, straight, joint_interp)``: path parameter and two (n, 3) tip paths.
    """
    arm = ArmModel()
    a, b = np.array([0.8, 0.0, 0.6]), np.array([0.8, 0.0, 1.6])
    qa, qb = arm.inverse_kinematics(a, "up"), arm.inverse_kinematics(b, "up")
    s = np.linspace(0.0, 1.0, n)
    straight = a + s[:, None] * (b - a)
    joint = np.array([arm.tip_position(qa + si * (qb - qa)) for si in s])
    return s, straight, joint


def write_figures(results, cases, out: Path) -> list[Path]:
    from .figures import _plt, _save

    plt = _plt()
    out = Path(out)
    paths = []
    for name in ("exp1", "exp2-integral"):
        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        fig.suptitle(f"{name}: tip deviation of the three controllers")
        for kind in CONTROLLERS:
            _, r, _ = results[name, kind]
            dev = deviation(r) * 1e3
            for i, ax in enumerate(axes):
                ax.plot(r["time"], dev[:, i], label=kind)
        for i, ax in enumerate(axes):
            ax.set_ylabel(f"{'xyz'[i]} dev. [mm]")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        paths.append(_save(fig, out / f"compare_{name}.png"))

    s, straight, joint = straight_line_vs_joint_interpolation()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(straight[:, 0], straight[:, 2], label="straight line in task space (task-space control)")
    ax.plot(joint[:, 0], joint[:, 2], "--", label="linear interpolation in joint space")
    ax.set_xlim(0.3, 1.3)
    ax.set_xlabel("x [m]"); ax.set_ylabel("z [m]"); ax.set_aspect("equal"); ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Fig. 6's point: the lift of exp2 (0.8, 0, 0.6) -> (0.8, 0, 1.6)")
    paths.append(_save(fig, out / "compare_fig6_paths.png"))

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, kind in zip(axes, CONTROLLERS):
        grid = np.array([[next(c[3] for c in cases if c[0] == kind and c[1] == m and c[2] == e)
                          for e in INERTIA_ERRORS] for m in PAYLOADS])
        im = ax.imshow(np.log10(np.clip(grid, 1.0, 1e4)), origin="lower", cmap="viridis", vmin=0, vmax=3)
        for i, m in enumerate(PAYLOADS):
            for j, e in enumerate(INERTIA_ERRORS):
                ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", color="w", fontsize=7)
        ax.set_xticks(range(len(INERTIA_ERRORS)), [f"{e:+.0%}" for e in INERTIA_ERRORS])
        ax.set_yticks(range(len(PAYLOADS)), [f"{m:g}" for m in PAYLOADS])
        ax.set_xlabel("error of nominal link inertias")
        if kind == CONTROLLERS[0]:
            ax.set_ylabel("payload [kg]")
        ax.set_title(kind)
    fig.colorbar(im, ax=axes, label="log10(max tip deviation / mm)")
    fig.suptitle("Robustness, exp2-integral: largest tip deviation [mm]")
    fig.savefig(out / "compare_robustness.png", dpi=110)
    plt.close(fig)
    paths.append(out / "compare_robustness.png")
    return paths


def _fmt(v, nd=1):
    return "diverged" if not math.isfinite(v) else f"{v:.{nd}f}"


def comparison_markdown(results, cases) -> str:
    lines = ["### exp1 and exp2: tip deviation and torques", "",
             "| scenario | controller | max x / y / z [mm] | RMS x / y / z [mm] | corner peak y / z [mm] "
             "| z at 4 s [mm] | settles (2 mm) after the stop [s] | peak torque 1 / 2 / 3 [N m] |",
             "|---|---|---|---|---|---|---|---|"]
    for (name, kind), (_, _, m) in results.items():
        mx = " / ".join(_fmt(v) for v in m["max_mm"])
        rms = " / ".join(_fmt(v) for v in m["rms_mm"])
        corner = " / ".join(_fmt(v) for v in m["corner_peak_mm"][1:]) if "corner_peak_mm" in m else "-"
        z_end = _fmt(m["z_end_mm"]) if "z_end_mm" in m else "-"
        settle = ("never" if m.get("settle_s") is not None and math.isnan(m["settle_s"])
                  else _fmt(m["settle_s"], 2) if "settle_s" in m else "-")
        tau = " / ".join(f"{v:.0f}" for v in m["tau_peak"])
        lines.append(f"| {name} | {kind} | {mx} | {rms} | {corner} | {z_end} | {settle} | {tau} |")
    lines += ["", "### Robustness (exp2-integral, payload as a physical mass): largest tip deviation [mm], "
              "over the whole lift / for t >= 3 s", ""]
    head = "| controller | payload [kg] | " + " | ".join(f"{e:+.0%}" for e in INERTIA_ERRORS) + " |"
    lines += [head, "|---|---|" + "---|" * len(INERTIA_ERRORS)]
    for kind in CONTROLLERS:
        for m in PAYLOADS:
            cells = []
            for e in INERTIA_ERRORS:
                c = next(c for c in cases if c[0] == kind and c[1] == m and c[2] == e)
                cells.append(f"{_fmt(c[3], 0)} / {_fmt(c[4], 1)}")
            lines.append(f"| {kind} | {m:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
