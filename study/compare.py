"""Task-space control against the joint-space baselines of the paper's introduction.

``python -m cosim compare --out DIR [--update-docs docs]`` runs exp1, exp2 and
exp2-integral for the four controllers (:data:`arm_app.scenarios.CONTROLLERS`: task-space,
joint PID, computed torque, task-space with the online payload estimate), then the
robustness studies on the sweep engine (:mod:`arm_app.sweep`, Dask, batched backend):
the 5 x 5 grid of payload mass x error of the nominal link inertias, and a Monte Carlo
over the same ranges; it writes the tables, the figures and (with ``--update-docs``)
``docs/comparison.md``.

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`arm_app.sweep`, :mod:`arm_app.sweep_metrics`,
:mod:`arm_app.sweep_spec`, :mod:`cosim.results`, :mod:`fmu_common.files`, :mod:`fmu_plant.arm`,
:mod:`study.analysis`, :mod:`study.figures`, numpy, pyarrow.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from fmu_plant.arm import ArmModel, ArmParams

from arm_app.direct import simulate_direct
from cosim.results import write_csv
from arm_app.scenarios import CONTROLLERS, build_scenario
from arm_app.sweep_metrics import settling_time
from arm_app.sweep_spec import Parameter, SweepSpec, check_spec

from .analysis import deviation, exp1_metrics

__all__ = [
    "INERTIA_ERRORS",
    "MC_SAMPLES",
    "MC_SEED",
    "PAYLOADS",
    "Robustness",
    "comparison_markdown",
    "grid_markdown",
    "grid_spec",
    "inertia_error_parameter",
    "monte_carlo",
    "monte_carlo_markdown",
    "monte_carlo_spec",
    "results_markdown",
    "robustness_grid",
    "run_comparison",
    "sweep",
]

PAYLOADS = (0.0, 7.5, 15.0, 22.5, 30.0)           # kg
INERTIA_ERRORS = (-0.30, -0.15, 0.0, 0.15, 0.30)   # relative error of the nominal links' masses and inertias
SETTLE_BAND = 2e-3                                  # m
LATE = 3.0                                          # s: the lift stops; "late" deviations are from here on
MC_SAMPLES = 200                                    # Monte Carlo draws per controller
MC_SEED = 2026


def metrics(sc, r) -> dict:
    t = r["time"]
    dev = deviation(r)
    out = {"max_mm": (np.abs(dev).max(axis=0) * 1e3).tolist(),
           "rms_mm": (np.sqrt((dev ** 2).mean(axis=0)) * 1e3).tolist(),
           "tau_peak": [float(np.abs(r[f"controller.tau[{i}]"]).max()) for i in range(1, sc.model().n + 1)]}
    if sc.trajectory_kind == "exp1":
        out["corner_peak_mm"] = exp1_metrics(sc, r)["corner_peak_mm"]
    else:
        end = sc.trajectory.t_end_motion
        out["z_end_mm"] = float(dev[-1, 2] * 1e3)
        out["settle_s"] = settling_time(t[t >= end] - end, dev[t >= end, 2], SETTLE_BAND)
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


def inertia_error_parameter(kind: str, values: tuple) -> Parameter:
    """The relative error of the nominal links' masses and principal inertias, one factor for all eight."""
    a = ArmParams()
    scale = (("controller.nominal.m2", a.m2), ("controller.nominal.m3", a.m3),
             *((f"controller.nominal.I2[{i + 1}]", v) for i, v in enumerate(a.I2)),
             *((f"controller.nominal.I3[{i + 1}]", v) for i, v in enumerate(a.I3)))
    return Parameter("inertia_error", kind, values, scale)


def _study(payload: Parameter, error: Parameter, samples: int = 1, seed: int = 0) -> SweepSpec:
    # exp2-integral with a payload (a physical mass) that no controller knows of, and a nominal
    # model whose links are off; the PID has no model: only its worst-case tuning uses the nominal links;
    # the estimating controller estimates the payload instead of integrating (as exp2-estimation)
    return check_spec(SweepSpec("exp2-integral", (Parameter("controller", "grid", CONTROLLERS), payload, error),
                                payload="mass", samples=samples, seed=seed, backend="batched",
                                metrics=("max_deviation", "final_deviation", "settling_time"), settle_band=SETTLE_BAND,
                                settle_from=LATE, cases_per_file=25))


def grid_spec() -> SweepSpec:
    """The 75-case grid: controller x payload :data:`PAYLOADS` x inertia error :data:`INERTIA_ERRORS`."""
    return _study(Parameter("plant.m_load", "grid", PAYLOADS), inertia_error_parameter("grid", INERTIA_ERRORS))


def monte_carlo_spec(samples: int = MC_SAMPLES, seed: int = MC_SEED) -> SweepSpec:
    """Each controller on ``samples`` draws of payload ~ U(0, 30) kg and inertia error ~ U(-30 %, +30 %)."""
    return _study(Parameter("plant.m_load", "uniform", (PAYLOADS[0], PAYLOADS[-1])),
                  inertia_error_parameter("uniform", (INERTIA_ERRORS[0], INERTIA_ERRORS[-1])), samples, seed)


@dataclass(frozen=True)
class Robustness:
    """The two robustness studies' results (``pyarrow.Table``, one row per case, see :mod:`arm_app.sweep`)."""

    grid: object
    monte_carlo: object
    mc_spec: SweepSpec

    def __len__(self) -> int:
        """The number of sweep cases of both studies."""
        return self.grid.num_rows + self.monte_carlo.num_rows


def _run(spec: SweepSpec, client, progress: bool):
    from arm_app.sweep import read_results, run_sweep

    with tempfile.TemporaryDirectory(prefix="compare-sweep-") as d:
        run_sweep(spec, Path(d) / "sweep", client=client, progress=progress, echo=lambda s: None)
        return read_results(Path(d) / "sweep")


def robustness_grid(client, progress: bool = False):
    """The grid's results on ``client`` (a ``distributed.Client``)."""
    return _run(grid_spec(), client, progress)


def monte_carlo(client, samples: int = MC_SAMPLES, progress: bool = False):
    """The Monte Carlo's results on ``client``."""
    return _run(monte_carlo_spec(samples), client, progress)


def sweep(workers: int | None = None, progress: bool = True, samples: int = MC_SAMPLES) -> Robustness:
    """Both robustness studies on a local Dask cluster of ``workers`` processes (progress bars on a terminal)."""
    from arm_app.sweep import open_client

    with open_client(workers) as client:
        print(f"robustness sweeps on dask, dashboard: {client.dashboard_link}")
        return Robustness(robustness_grid(client, progress), monte_carlo(client, samples, progress),
                          monte_carlo_spec(samples))


def _rows(table) -> list[dict]:
    return table.to_pylist()


def _grid_cell(rows, kind, m, e) -> dict:
    return next(r for r in rows if r["controller"] == kind and r["plant.m_load"] == m and r["inertia_error"] == e)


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


def write_figures(results, cases: Robustness, out: Path) -> list[Path]:
    """The comparison's figures, and the robustness studies' rows as Parquet files beside them."""
    import pyarrow.parquet as pq

    from .figures import pyplot, save_figure
    from fmu_common.files import atomic_write

    plt = pyplot()
    out = Path(out)
    paths = []
    for name in ("exp1", "exp2-integral"):
        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
        fig.suptitle(f"{name}: tip deviation of the {len(CONTROLLERS)} controllers")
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
        paths.append(save_figure(fig, out / f"compare_{name}.png"))

    _, straight, joint = straight_line_vs_joint_interpolation()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(straight[:, 0], straight[:, 2], label="straight line in task space (task-space control)")
    ax.plot(joint[:, 0], joint[:, 2], "--", label="linear interpolation in joint space")
    ax.set_xlim(0.3, 1.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Fig. 6's point: the lift of exp2 (0.8, 0, 0.6) -> (0.8, 0, 1.6)")
    paths.append(save_figure(fig, out / "compare_fig6_paths.png"))

    rows = _rows(cases.grid)
    fig, axes = plt.subplots(1, len(CONTROLLERS), figsize=(4.3 * len(CONTROLLERS), 4))
    for ax, kind in zip(axes, CONTROLLERS):
        grid = np.array([[_grid_cell(rows, kind, m, e)["max_dev_norm"] * 1e3 for e in INERTIA_ERRORS]
                         for m in PAYLOADS])
        im = ax.imshow(np.log10(np.clip(grid, 1.0, 1e4)), origin="lower", cmap="viridis", vmin=0, vmax=3)
        for i in range(len(PAYLOADS)):
            for j in range(len(INERTIA_ERRORS)):
                ax.text(j, i, _fmt(grid[i, j], 0), ha="center", va="center", color="w", fontsize=7)
        ax.set_xticks(range(len(INERTIA_ERRORS)), [f"{e:+.0%}" for e in INERTIA_ERRORS])
        ax.set_yticks(range(len(PAYLOADS)), [f"{m:g}" for m in PAYLOADS])
        ax.set_xlabel("error of nominal link inertias")
        if kind == CONTROLLERS[0]:
            ax.set_ylabel("payload [kg]")
        ax.set_title(kind)
    fig.colorbar(im, ax=axes, label="log10(max tip deviation / mm)")
    fig.suptitle("Robustness, exp2-integral: largest tip deviation [mm]")
    atomic_write(out / "compare_robustness.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    paths.append(out / "compare_robustness.png")

    mc = _rows(cases.monte_carlo)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, col, what in zip(axes, ("max_dev_norm", "late_dev_norm"),
                             ("over the whole lift", f"for t >= {LATE:g} s")):
        for kind in CONTROLLERS:
            v = np.sort([r[col] * 1e3 for r in mc if r["controller"] == kind and not r["failed"]])
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=kind)
        ax.set_xscale("log")
        ax.set_xlabel(f"largest tip deviation {what} [mm]")
        ax.set_ylabel("fraction of cases")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Monte Carlo, exp2-integral: payload U(0, 30) kg x nominal inertia error U(-30 %, +30 %), "
                 f"{cases.mc_spec.samples} draws per controller (empirical CDF)", fontsize=10)
    paths.append(save_figure(fig, out / "compare_monte_carlo.png"))
    for name, table in (("robustness_grid", cases.grid), ("robustness_monte_carlo", cases.monte_carlo)):
        paths.append(atomic_write(out / f"{name}.parquet", partial(pq.write_table, table)))
    return paths


def _fmt(v, nd=1):
    return "failed" if not math.isfinite(v) else f"{v:.{nd}f}"


def results_markdown(results) -> str:
    """The table of exp1 and exp2 for every controller."""
    lines = ["### exp1 and exp2: tip deviation and torques", "",
             ("| scenario | controller | max x / y / z [mm] | RMS x / y / z [mm] | corner peak y / z [mm] "
              "| z at 4 s [mm] | settles (2 mm) after the stop [s] | peak torque 1 / 2 / 3 [N m] |"),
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
    return "\n".join(lines)


def grid_markdown(table) -> str:
    """The 5 x 5 grid per controller: each controller's worst case, then every case (over the lift / t >= 3 s)."""
    rows = _rows(table)
    lines = [("### Robustness (exp2-integral, payload as a physical mass): largest tip deviation [mm], "
              f"over the whole lift / for t >= {LATE:g} s"), "",
             (f"| controller | failed | worst over the lift [mm] (payload, inertia error) | worst for t >= {LATE:g} s "
              "[mm] | worst at 4 s [mm] |"), "|---|---|---|---|---|"]
    for kind in CONTROLLERS:
        mine = [r for r in rows if r["controller"] == kind]
        ok = [r for r in mine if not r["failed"]]
        w = max(ok, key=lambda r: r["max_dev_norm"])
        end = max(math.hypot(r["final_dev_x"], r["final_dev_y"], r["final_dev_z"]) for r in ok)
        lines.append(f"| {kind} | {len(mine) - len(ok)} | {_fmt(w['max_dev_norm'] * 1e3)} "
                     f"({w['plant.m_load']:g} kg, {w['inertia_error']:+.0%}) | "
                     f"{_fmt(max(r['late_dev_norm'] for r in ok) * 1e3, 1)} | {_fmt(end * 1e3, 2)} |")
    head = "| controller | payload [kg] | " + " | ".join(f"{e:+.0%}" for e in INERTIA_ERRORS) + " |"
    lines += ["", head, "|---|---|" + "---|" * len(INERTIA_ERRORS)]
    for kind in CONTROLLERS:
        for m in PAYLOADS:
            cells = []
            for e in INERTIA_ERRORS:
                c = _grid_cell(rows, kind, m, e)
                cells.append(f"{_fmt(c['max_dev_norm'] * 1e3, 0)} / {_fmt(c['late_dev_norm'] * 1e3, 1)}")
            lines.append(f"| {kind} | {m:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def monte_carlo_markdown(table, spec: SweepSpec) -> str:
    """Quantiles of the largest tip deviation per controller, and each controller's worst case."""
    rows = _rows(table)
    lines = [(f"### Monte Carlo (exp2-integral, payload ~ U(0, 30) kg as a physical mass, nominal inertia "
              f"error ~ U(-30 %, +30 %), {spec.samples} draws per controller, seed {spec.seed}): "
              "largest tip deviation [mm]"), "",
             (f"| controller | cases | failed | median | 90 % | max | median for t >= {LATE:g} s "
              f"| 90 % for t >= {LATE:g} s | worst case: case / payload [kg] / inertia error |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for kind in CONTROLLERS:
        mine = [r for r in rows if r["controller"] == kind]
        ok = [r for r in mine if not r["failed"]]
        dev = np.array([r["max_dev_norm"] for r in ok]) * 1e3
        late = np.array([r["late_dev_norm"] for r in ok]) * 1e3
        worst = max(ok, key=lambda r: r["max_dev_norm"])
        q = [_fmt(v, 1) for v in (np.median(dev), np.quantile(dev, 0.9), dev.max(), np.median(late),
                                  np.quantile(late, 0.9))]
        lines.append(f"| {kind} | {len(mine)} | {len(mine) - len(ok)} | " + " | ".join(q)
                     + f" | {worst['case']} / {worst['plant.m_load']:.2f} / {worst['inertia_error']:+.3f} |")
    return "\n".join(lines)


def comparison_markdown(results, cases: Robustness) -> str:
    """The generated block of ``docs/comparison.md``."""
    return "\n\n".join((results_markdown(results), grid_markdown(cases.grid),
                         monte_carlo_markdown(cases.monte_carlo, cases.mc_spec)))
