"""Throughput of the batched direct simulation (case-steps per second, one core) against the scalar one.

Run: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python bench/bench_batch.py [--cases 1000 10000]
[--t-end 0.5] [--repeat 3]``. The cases are exp2-integral with the payload uniform in 0-30 kg (a
physical mass) and the nominal inertias off by up to +-30 % (seeded); only the figures of merit are
recorded. Prints figures from this one run; nothing here is asserted.
"""
from __future__ import annotations

import argparse
import os
import time
import timeit

import numpy as np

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


def best_of(fn, repeat: int) -> float:
    """The least CPU time of ``repeat`` runs of ``fn``, s."""
    return min(timeit.repeat(fn, number=1, repeat=repeat, timer=time.process_time))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, nargs="+", default=[100, 1000, 10000], help="batch sizes N")
    ap.add_argument("--t-end", type=float, default=0.5, help="simulated time per case, s (1 ms steps)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per size; the best CPU time is reported")
    args = ap.parse_args(argv)
    threads = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    print(f"exp2-integral Monte Carlo, t_end = {args.t_end} s, h = 1 ms; threads: {threads}")
    one = monte_carlo(1, args.t_end)[0]
    scalar = best_of(lambda: simulate_direct(one), args.repeat) / one.n_steps
    print(f"scalar simulate_direct: {scalar * 1e6:.1f} us per case-step = {1 / scalar:,.0f} case-steps/s")
    print(f"{'N':>7}{'CPU [s]':>10}{'case-steps/s':>16}{'us/step (all N)':>17}{'vs scalar':>11}")
    for n in args.cases:
        cases = monte_carlo(n, args.t_end)
        cpu = best_of(lambda c=cases: simulate_batch(c), args.repeat)
        rate = n * cases[0].n_steps / cpu
        print(f"{n:>7}{cpu:>10.3f}{rate:>16,.0f}{cpu / cases[0].n_steps * 1e6:>17.1f}{rate * scalar:>10.1f}x")


if __name__ == "__main__":
    main()
