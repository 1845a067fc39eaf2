"""Pick and place through the FMUs: scenario ``exp2-pick-place``, the plant's gripper input closing on a resting
20 kg payload during the lift of experiment 2 and opening at rest, by the master's timed events on ``plant.grip``;
the task-space controller with the online estimate follows each change.

``python -m study.pick_place --out DIR`` runs the scenario through the FMU master in both algorithms, checks each
run against :func:`arm_app.direct.simulate_direct` (with the one-step delay for Jacobi) on every column to the bit,
writes ``DIR/pick_place.png`` (Gauss-Seidel) and prints the metrics of both.

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`arm_app.systems`, :mod:`cosim.master`,
:mod:`study.figures`, numpy.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from arm_app.systems import RECORD, scenario_system

__all__ = ["ALGORITHMS", "pick_place_scenario", "grip_events", "grip_at", "run_fmus", "same_as_direct", "metrics",
           "write_figure", "main"]

ALGORITHMS = ("gauss-seidel", "jacobi")


def pick_place_scenario(overrides: dict | None = None):
    """``exp2-pick-place`` (:mod:`arm_app.scenarios`), with ``overrides`` as :func:`~arm_app.scenarios.build_scenario`
    takes them."""
    return build_scenario("exp2-pick-place", "mass", overrides)


def grip_events(sc) -> list[tuple[float, float]]:
    """``[(time, grip), ...]`` of the scenario's events on ``plant.grip``, in time order."""
    return [(t, float(v)) for t, inst, var, v in sorted(sc.events, key=lambda e: e[0])
            if (inst, var) == ("plant", "grip")]


def grip_at(sc, t) -> np.ndarray:
    """The gripper command in force over the step from each ``t`` (the plant FMU's start value 1, closed,
    before the first event; an event acts from the first communication point at or after its time)."""
    t = np.asarray(t, dtype=float)
    g = np.ones_like(t)
    for t_k, v in grip_events(sc):
        g[t >= t_k - 1e-9 * sc.h] = v
    return g


def run_fmus(sc, algorithm: str = "gauss-seidel", fmus: dict | None = None) -> np.ndarray:
    """The closed loop of ``sc`` through the plant, controller and trajectory FMUs, with the scenario's timed
    events (:func:`arm_app.systems.simulate_fmus`); the columns of the direct simulation and
    ``controller.m_load_hat``."""
    from cosim.master import CoSimulation
    from arm_app.systems import scenario_events

    system = scenario_system(sc, fmus)
    return CoSimulation(system, sc.h, algorithm, record=[*RECORD, "controller.m_load_hat"],
                        events=scenario_events(sc)).run(sc.t_end)


def same_as_direct(sc, run: np.ndarray, algorithm: str) -> list[str]:
    """The columns where ``run`` differs from the direct simulation by any bit (empty: none); Jacobi against
    the direct simulation with the one-step delay."""
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    return [c for c in direct.dtype.names if not np.array_equal(run[c], direct[c])]


def metrics(sc, run: np.ndarray) -> dict:
    """Per gripper change after the start: when the estimate is within 1 % of the payload held (0 kg: within
    0.2 kg) for good, the largest tip error in the 0.5 s after it, and the largest error from 1 s after it to
    the next change."""
    t, m = run["time"], run["controller.m_load_hat"]
    axes = range(1, len(sc.task) + 1)            # the arm's task axes
    p = np.column_stack([run[f"plant.p[{i}]"] for i in axes])
    p_ref = np.column_stack([run[f"trajectory.p_ref[{i}]"] for i in axes])
    e = np.linalg.norm(p - p_ref, axis=1)
    out = []
    changes = [(t_k, g) for t_k, g in grip_events(sc) if t_k > 0.0]
    for i, (t_k, g) in enumerate(changes):
        end = changes[i + 1][0] if i + 1 < len(changes) else t[-1] + sc.h
        # the estimate at t_n is the one computed from the sample that ends at t_n: it first sees the
        # payload picked up at t_k in the row after t_k
        target = sc.plant.m_load * (g >= 0.5)
        span = (t > t_k + 1e-12) & (t < end + 1e-12)
        tol = max(0.01 * target, 0.2)
        bad = np.nonzero(span & (np.abs(m - target) > tol))[0]
        settle = (t[bad[-1] + 1] - t_k) if bad.size else 0.0
        during = span & (t <= t_k + 0.5 + 1e-12)
        after = span & (t >= t_k + 1.0 - 1e-12)
        out.append({"t": t_k, "grip": g, "target_kg": target, "m_settle_s": float(settle),
                    "e_max_0.5s_mm": float(e[during].max() * 1e3), "e_max_after_1s_mm": float(e[after].max() * 1e3)})
    return {"events": out, "e_peak_mm": float(e.max() * 1e3)}


def write_figure(sc, run: np.ndarray, path: Path) -> Path:
    from study.figures import pyplot, save_figure

    plt = pyplot()
    t = run["time"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    ax[0].plot(t, run["controller.m_load_hat"], label="estimate m_hat")
    ax[0].step(t, sc.plant.m_load * (grip_at(sc, t) >= 0.5), "--", where="post", label="payload held")
    ax[0].set_ylabel("kg")
    ax[0].legend()
    for i, c in enumerate(sc.task):
        ax[1].plot(t, (run[f"plant.p[{i + 1}]"] - run[f"trajectory.p_ref[{i + 1}]"]) * 1e3, label=f"e_{c}")
    ax[1].set_ylabel("tip error, mm")
    ax[1].legend()
    for i in range(sc.model().n):
        ax[2].plot(t, run[f"controller.tau[{i + 1}]"], label=f"tau_{i + 1}")
    ax[2].set_ylabel("N m")
    ax[2].set_xlabel("t, s")
    ax[2].legend()
    for a in ax:
        for t_k, _ in grip_events(sc):
            if t_k > 0.0:
                a.axvline(t_k, color="grey", lw=0.5)
    fig.suptitle("Pick (gripper closes) and place (opens) through the FMUs, timed events on plant.grip")
    return save_figure(fig, path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m study.pick_place", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path, help="directory of the figure")
    args = p.parse_args(argv)
    sc = pick_place_scenario()
    ok = True
    args.out.mkdir(parents=True, exist_ok=True)
    for algorithm in ALGORITHMS:
        run = run_fmus(sc, algorithm)
        differ = same_as_direct(sc, run, algorithm)
        ok = ok and not differ
        print(f"{algorithm}: the FMU run equals the direct simulation to the bit on every column: {not differ}"
              + (f" (differs: {', '.join(differ)})" if differ else ""))
        for ev in metrics(sc, run)["events"]:
            print(f"  {ev}")
        if algorithm == "gauss-seidel":
            print(f"  figure {write_figure(sc, run, args.out / 'pick_place.png')}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
