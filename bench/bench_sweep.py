"""How a sweep's time grows with cases and workers, on a LocalCluster of this machine.

Run: ``python bench/bench_sweep.py [--repeat N] [--skip-fmu]``. Prints, per configuration,
the best of N wall times of :func:`cosim.sweep.run_sweep` on an already started cluster
(writing the Parquet files included; starting the cluster is printed apart), the cases
per second, and the speed-up of 2 workers over 1. The configurations: the comparison's
75-case robustness grid through the FMUs (``fmu`` backend), and the comparison's Monte
Carlo with the ``direct`` backend at 30, 60 and 120 cases. Nothing is asserted: the
figures depend on the machine and on what else runs on it.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from study.compare import grid_spec, monte_carlo_spec
from cosim.sweep import open_client, run_sweep


def timed_sweep(spec, client, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
            t0 = time.perf_counter()
            rep = run_sweep(spec, Path(d) / "s", client=client, progress=False, echo=lambda s: None)
            best = min(best, time.perf_counter() - t0)
            if not rep.complete or rep.n_failed:
                raise RuntimeError(f"benchmark sweep incomplete or with failures: {rep}")
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--skip-fmu", action="store_true", help="only the direct backend")
    args = ap.parse_args(argv)
    configs = [] if args.skip_fmu else [("75-case grid, fmu backend", replace(grid_spec(), backend="fmu"))]
    configs += [(f"Monte Carlo {3 * n} cases, direct backend", monte_carlo_spec(samples=n)) for n in (10, 20, 40)]
    walls = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        with open_client(workers=workers) as client:
            print(f"{workers} worker(s): LocalCluster started in {time.perf_counter() - t0:.1f} s")
            for name, spec in configs:
                walls[name, workers] = timed_sweep(spec, client, args.repeat)
                print(f"  {name}: {walls[name, workers]:.1f} s", flush=True)
    print(f"\nbest of {args.repeat}, cluster start excluded\n")
    print("| sweep | cases | 1 worker [s] | 2 workers [s] | cases/s on 2 | speed-up 2 vs 1 |")
    print("|---|---|---|---|---|---|")
    for name, spec in configs:
        one, two = walls[name, 1], walls[name, 2]
        print(f"| {name} | {spec.n_cases} | {one:.1f} | {two:.1f} | {spec.n_cases / two:.1f} | {one / two:.2f} |")


if __name__ == "__main__":
    main()
