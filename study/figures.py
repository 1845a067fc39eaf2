"""Figures in the style of the paper's Figs 3-9 (matplotlib, written to files).

Imports: :mod:`study.analysis`, :mod:`study.experiments`, matplotlib, numpy.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from fmu_common.files import atomic_write

from .analysis import deviation
from .experiments import PAYLOAD_STEP, replay_payload_estimate, simulate_payload_step


def pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - the demo installs the 'plots' extra
        raise RuntimeError("figures need matplotlib: pip install '.[plots]'") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path) -> Path:
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def _stack(plt, n, title):
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n), sharex=True)
    fig.suptitle(title)
    return fig, np.atleast_1d(axes)


def write_figures(results: dict, scenarios: dict, out: Path) -> list[Path]:
    """Write fig3..fig9 PNGs for the results of :func:`study.experiments.run_all`."""
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    r1 = results["exp1"]
    t = r1["time"]
    # the sizes of exp1's arm: its task axes, its joints 1 .. n
    ax_names, joints = scenarios["exp1"].task, range(1, scenarios["exp1"].model().n + 1)

    fig = plt.figure(figsize=(10, 4))
    fig.suptitle("Fig. 3  Position reference, experiment 1 (square on a moving workpiece)")
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(r1["trajectory.p_ref[2]"], r1["trajectory.p_ref[3]"], label="reference (base frame)")
    ax.plot(r1["plant.p[2]"], r1["plant.p[3]"], "--", label="tip")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    for i, a in enumerate(ax_names, start=1):
        ax2.plot(t, r1[f"trajectory.p_ref[{i}]"], label=f"{a}_ref")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("position [m]")
    ax2.legend(fontsize=8)
    paths.append(save_figure(fig, out / "fig3_reference.png"))

    dev = deviation(r1) * 1e3
    for title, series, label, name in (
            ("Fig. 4  Position deviation, experiment 1", [dev[:, i] for i in range(len(ax_names))],
             [f"{a} dev. [mm]" for a in ax_names], "fig4_deviation.png"),
            ("Fig. 5  Joint torques (commanded), experiment 1", [r1[f"controller.tau[{i}]"] for i in joints],
             [f"tau{i} [N m]" for i in joints], "fig5_torques.png"),
            ("Fig. 6  Joint angles, experiment 1", [r1[f"plant.q[{i}]"] for i in joints],
             [f"q{i} [rad]" for i in joints], "fig6_joint_angles.png")):
        fig, axes = _stack(plt, len(series), title)
        for a, y, ylabel in zip(axes, series, label):
            a.plot(t, y)
            a.set_ylabel(ylabel)
            a.grid(alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        paths.append(save_figure(fig, out / name))

    for key, name, title in (("exp2", "fig7_lift.png", "Fig. 7  Lift of an unknown 20 kg load, no integral action"),
                             ("exp2-integral", "fig8_lift_integral.png",
                              "Fig. 8  Lift with integral action in z (K_I = -350)")):
        fig, axes = _stack(plt, 2, title)
        for label, r in results[key].items():
            axes[0].plot(r["time"], r["plant.p[3]"], label=f"tip z, payload {label}")
            axes[1].plot(r["time"], deviation(r)[:, 2] * 1e3, label=label)
        r = next(iter(results[key].values()))
        axes[0].plot(r["time"], r["trajectory.p_ref[3]"], "k--", label="reference")
        axes[0].set_ylabel("z [m]")
        axes[0].legend(fontsize=8)
        axes[1].set_ylabel("z dev. [mm]")
        axes[1].set_xlabel("t [s]")
        axes[1].legend(fontsize=8)
        for a in axes:
            a.grid(alpha=0.3)
        paths.append(save_figure(fig, out / name))

    fig, axes = _stack(plt, 2, "Fig. 9  Joint torques tau2, tau3, lift with integral action")
    for label, r in results["exp2-integral"].items():
        for j, a in zip((2, 3), axes):
            a.plot(r["time"], r[f"controller.tau[{j}]"], label=f"commanded, payload {label}")
    tau_max = scenarios["exp2-integral"]["weight"].plant.tau_max
    for j, a in zip((2, 3), axes):
        a.axhline(tau_max[j - 1], color="r", ls=":", label="torque limit")
        a.axhline(-tau_max[j - 1], color="r", ls=":")
        a.set_ylabel(f"tau{j} [N m]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / "fig9_lift_torques.png"))
    paths += _estimation_figures(plt, results, scenarios, out)
    return paths


def _estimation_figures(plt, results, scenarios, out: Path) -> list[Path]:
    """Fig. 10: the lift with the payload estimate beside integral action; Fig. 11: a payload step."""
    runs = (("payload estimate", "exp2-estimation"), ("estimate + K_I rule", "exp2-estimation-rule"),
            ("K_I rule (-141)", "exp2-integral-rule"), ("K_I = -350", "exp2-integral"))
    fig, axes = _stack(plt, 3, "Fig. 10  Lift of the 20 kg load (a physical mass): payload estimate vs integral action")
    for label, key in runs:
        r = results[key]["mass"]
        axes[0].plot(r["time"], r["plant.p[3]"], label=label)
        axes[1].plot(r["time"], deviation(r)[:, 2] * 1e3, label=label)
        if scenarios[key]["mass"].controller.payload_estimation:
            axes[2].plot(r["time"], replay_payload_estimate(scenarios[key]["mass"], r), label=label)
    r = results["exp2-estimation"]["mass"]
    axes[0].plot(r["time"], r["trajectory.p_ref[3]"], "k--", label="reference")
    axes[2].axhline(scenarios["exp2-estimation"]["mass"].plant.m_load, color="k", ls=":", label="true payload")
    for a, ylabel in zip(axes, ("z [m]", "z dev. [mm]", "estimate m_hat [kg]")):
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    axes[1].set_ylim(-120, 90)
    axes[-1].set_xlabel("t [s]")
    paths = [save_figure(fig, out / "fig10_lift_estimation.png")]

    t_step, *after, t_end = PAYLOAD_STEP
    sc = replace(scenarios["exp2-estimation"]["mass"], t_end=t_end)
    fig, axes = _stack(plt, 2, f"Fig. 11  Payload step at t = {t_step:g} s after the lift (20 kg -> "
                               f"{' kg / '.join(f'{m:g}' for m in after)} kg)")
    for m_after in after:
        t, dev, m_hat = simulate_payload_step(sc, t_step, m_after)
        axes[0].plot(t, dev[:, 2] * 1e3, label=f"-> {m_after:g} kg")
        axes[1].plot(t, m_hat, label=f"-> {m_after:g} kg")
    for a, ylabel in zip(axes, ("z dev. [mm]", "estimate m_hat [kg]")):
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    paths.append(save_figure(fig, out / "fig11_payload_step.png"))
    return paths
