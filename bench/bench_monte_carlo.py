"""The 10,000-case Monte Carlo of exp2-integral on the sweep engine with the batched backend.

Run: ``python bench/bench_monte_carlo.py [--samples 10000] [--workers 2] [--backend batched]
[--repeat 1]``. Payload ~ U(0, 30) kg as a physical mass, nominal link masses and inertias off by
U(-30 %, +30 %) (the comparison's factor, ``study.compare.inertia_error_parameter``), task-space
controller with K_I = -350 in z, 4 s at h = 1 ms: 4.0e7 case-steps. A ``LocalCluster`` of
``--workers`` processes is started first (its start is printed, not counted); each run writes its
Parquet files into a fresh temporary folder (counted). Prints the wall time, the workers' CPU time
(``getrusage`` of each worker process, before and after) and the load average; asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from arm_app.sweep import open_client, read_results, run_sweep
from arm_app.sweep_spec import Parameter, SweepSpec, check_spec
from study.compare import inertia_error_parameter


def monte_carlo_spec(samples: int, backend: str, seed: int = 2026) -> SweepSpec:
    """``samples`` draws of payload and inertia error, exp2-integral, task-space control."""
    return check_spec(SweepSpec("exp2-integral", (Parameter("plant.m_load", "uniform", (0.0, 30.0)),
                                                  inertia_error_parameter("uniform", (-0.3, 0.3))),
                                payload="mass", samples=samples, seed=seed, backend=backend,
                                settle_band=2e-3, settle_from=3.0, cases_per_file=1000))


def worker_cpu() -> float:
    """CPU time (user + system) of this worker process so far, s (run on each worker)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", default="batched", choices=("batched", "direct"))
    ap.add_argument("--repeat", type=int, default=1, help="runs; each is printed, then the best wall time")
    args = ap.parse_args(argv)
    spec = monte_carlo_spec(args.samples, args.backend)
    steps = args.samples * 4001
    print(f"exp2-integral Monte Carlo: {spec.n_cases} cases x 4001 samples = {steps:.3g} case-steps, "
          f"backend {args.backend}, {args.workers} workers; load average before: {os.getloadavg()}")
    t0 = time.perf_counter()
    with open_client(args.workers) as client:
        print(f"LocalCluster of {args.workers} started in {time.perf_counter() - t0:.1f} s (not counted)")
        walls = []
        for k in range(args.repeat):
            cpu0 = sum(client.run(worker_cpu).values())
            with tempfile.TemporaryDirectory(prefix="bench-mc-") as d:
                rep = run_sweep(spec, Path(d) / "mc", client=client, progress=False, echo=lambda s: None)
                table = read_results(Path(d) / "mc", columns=["case", "failed", "max_dev_norm"])
            cpu = sum(client.run(worker_cpu).values()) - cpu0
            walls.append(rep.wall_s)
            dev = sorted(table.column("max_dev_norm").to_numpy() * 1e3)
            print(f"run {k + 1}: {rep.n_run} cases ({rep.n_failed} failed) in {rep.wall_s:.1f} s wall, "
                  f"{cpu:.1f} s CPU on the workers = {steps / cpu:,.0f} case-steps per CPU-second; "
                  f"{rep.n_run / rep.wall_s:,.0f} cases/s; largest deviation median {dev[len(dev) // 2]:.1f} mm, "
                  f"max {dev[-1]:.1f} mm; load average after: {os.getloadavg()}")
    print(f"best wall time of {args.repeat}: {min(walls):.1f} s")


if __name__ == "__main__":
    main()
