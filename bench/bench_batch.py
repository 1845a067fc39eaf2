"""Throughput of the batched direct simulation (case-steps per second, one core) against the scalar one, for the
paper's arm and the planar two-link arm (a chain described as data).

Run: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python bench/bench_batch.py [--arm paper planar2]
[--cases 100 1000 10000] [--t-end 0.5] [--repeat 3] [--baseline DIR]``. The paper arm's cases are exp2-integral
with the payload uniform in 0-30 kg (a physical mass) and the nominal inertias off by up to +-30 % (seeded); the
planar arm's planar2-lift (the vertical lift of its tip, integral action on x and z), the payload uniform in
0-3 kg and unknown to the controller, the nominal link masses off by up to +-30 %.
Only the figures of merit are recorded.
``--baseline DIR`` also times the paper arm's batch of the source tree ``DIR`` (another checkout): both trees'
batches then run in fresh subprocesses, alternating run by run, so that both figures come from one run under the
same conditions.
Prints figures from this one run; nothing here is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import timeit

import numpy as np

import arm_app
from arm_app.batch import simulate_batch
from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario


def monte_carlo(n: int, t_end: float, seed: int = 0) -> list:
    """``n`` exp2-integral cases: payload U(0, 30) kg, nominal link masses and waist inertia x U(0.7, 1.3)."""
    rng = np.random.default_rng(seed)
    out = []
    for m_load, err in zip(rng.uniform(0.0, 30.0, n), rng.uniform(0.7, 1.3, n), strict=True):
        out.append(build_scenario("exp2-integral", "mass", {
            "t_end": t_end, "plant.m_load": float(m_load), "controller.nominal.m2": 25.0 * err,
            "controller.nominal.m3": 20.0 * err, "controller.nominal.I1": 3.0 * err}))
    return out


def planar_monte_carlo(n: int, t_end: float, seed: int = 0) -> list:
    """``n`` planar2-lift cases: payload U(0, 3) kg, unknown to the controller, nominal link masses x U(0.7, 1.3)."""
    rng = np.random.default_rng(seed)
    out = []
    for m_load, err in zip(rng.uniform(0.0, 3.0, n), rng.uniform(0.7, 1.3, n), strict=True):
        out.append(build_scenario("planar2-lift", "mass", {
            "t_end": t_end, "plant.m_load": float(m_load), "controller.nominal.m_load": 0.0,
            "controller.nominal.mass[1]": 4.0 * err, "controller.nominal.mass[2]": 3.0 * err}))
    return out


ARMS = {"paper": monte_carlo, "planar2": planar_monte_carlo}


def best_of(fn, repeat: int) -> float:
    """The least CPU time of ``repeat`` runs of ``fn``, s."""
    return min(timeit.repeat(fn, number=1, repeat=repeat, timer=time.process_time))


HERE = os.path.dirname(os.path.dirname(os.path.realpath(arm_app.__file__)))     # the tree of the code timed


def tree_cpu(tree: str, n: int, t_end: float) -> float:
    """The CPU time of one paper-arm batch of ``n`` cases with the code of the source tree ``tree``, s."""
    env = {**os.environ, "PYTHONPATH": tree}
    out = subprocess.run([sys.executable, __file__, "--worker", str(n), str(t_end)], env=env, cwd=tree,
                         capture_output=True, text=True, check=True)
    reply = json.loads(out.stdout.strip().splitlines()[-1])
    if not reply["module"].startswith(os.path.realpath(tree)):
        raise RuntimeError(f"the baseline imported {reply['module']}, not the tree {tree}")
    return reply["cpu"]


def worker(n: int, t_end: float) -> None:
    """``--worker``: time one paper-arm batch here (the subprocess of :func:`tree_cpu`)."""
    cases = monte_carlo(n, t_end)
    cpu = best_of(lambda: simulate_batch(cases), 1)
    print(json.dumps({"cpu": cpu, "module": os.path.realpath(arm_app.__file__)}))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arm", nargs="+", choices=tuple(ARMS), default=list(ARMS), help="the arms to time")
    ap.add_argument("--cases", type=int, nargs="+", default=[100, 1000, 10000], help="batch sizes N")
    ap.add_argument("--t-end", type=float, default=0.5, help="simulated time per case, s (1 ms steps)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per size; the best CPU time is reported")
    ap.add_argument("--baseline", metavar="DIR", help="also time the paper arm's batch of the source tree DIR")
    ap.add_argument("--worker", nargs=2, metavar=("N", "T_END"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(int(args.worker[0]), float(args.worker[1]))
        return
    threads = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    print(f"code: {os.path.dirname(os.path.realpath(arm_app.__file__))}; t_end = {args.t_end} s, h = 1 ms; "
          f"threads: {threads}")
    for arm in args.arm:
        make = ARMS[arm]
        one = make(1, args.t_end)[0]
        scalar = best_of(lambda c=one: simulate_direct(c), args.repeat) / one.n_steps
        print(f"\n{arm}: scalar loop {scalar * 1e6:.1f} us per case-step = {1 / scalar:,.0f} case-steps/s")
        base = args.baseline and arm == "paper"
        print(f"{'N':>7}{'CPU [s]':>10}{'case-steps/s':>16}{'us/case-step':>14}{'vs scalar':>11}"
              + (f"{'baseline us/case-step':>23}{'this/baseline':>15}" if base else ""))
        for n in args.cases:
            cases = make(n, args.t_end)
            steps = n * cases[0].n_steps
            cpu, cpu_base = [], []
            for _ in range(args.repeat):
                if base:        # both trees in a fresh subprocess each, alternating: the same conditions
                    cpu_base.append(tree_cpu(args.baseline, n, args.t_end))
                    cpu.append(tree_cpu(HERE, n, args.t_end))
                else:
                    cpu.append(best_of(lambda c=cases: simulate_batch(c), 1))
            c = min(cpu)
            line = f"{n:>7}{c:>10.3f}{steps / c:>16,.0f}{c / steps * 1e6:>14.3f}{steps / c * scalar:>10.1f}x"
            if base:
                b = min(cpu_base)
                line += f"{b / steps * 1e6:>23.3f}{c / b:>15.3f}"
            print(line)


if __name__ == "__main__":
    main()
