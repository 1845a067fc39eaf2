"""How a sweep's time grows with cases and workers, on a LocalCluster of this machine.

Run: ``python bench/bench_sweep.py [--repeat N] [--skip-fmu] [--skip-direct]``. Prints, per
configuration, the best of N wall times of :func:`arm_app.sweep.run_sweep` on an already started
cluster (writing the Parquet files included; starting the cluster is printed apart; the runs
on 1 and 2 workers interleaved, so both meet the machine's load alike), the speed-up of 2
workers over 1, and the CPU seconds the workers spent (``time.process_time`` in each worker): the
work that running on 2 workers adds, whatever else the machine runs. The configurations: the comparison's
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
from arm_app.sweep import open_client, run_sweep


def worker_cpu(client) -> list[float]:
    """CPU seconds each worker process has used so far."""
    return sorted(client.run(time.process_time).values())


def timed_sweep(spec, client) -> tuple[float, list[float]]:
    """Wall time of one sweep, and the CPU seconds each worker spent on it."""
    cpu0 = client.run(time.process_time)
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        t0 = time.perf_counter()
        rep = run_sweep(spec, Path(d) / "s", client=client, progress=False, echo=lambda s: None)
        wall = time.perf_counter() - t0
    cpu = [v - cpu0[w] for w, v in client.run(time.process_time).items()]
    if not rep.complete or rep.n_failed:
        raise RuntimeError(f"benchmark sweep incomplete or with failures: {rep}")
    return wall, cpu


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--skip-fmu", action="store_true", help="leave out the fmu backend")
    ap.add_argument("--skip-direct", action="store_true", help="leave out the direct backend")
    args = ap.parse_args(argv)
    configs = [] if args.skip_direct else [
        (f"Monte Carlo {3 * n} cases, direct backend", monte_carlo_spec(samples=n)) for n in (10, 20, 40)]
    if not args.skip_fmu:
        configs.insert(0, ("75-case grid, fmu backend", replace(grid_spec(), backend="fmu")))
    walls, cpus = {}, {}
    for r in range(args.repeat):            # 1 and 2 workers interleaved, so both meet the machine's load alike
        for workers in (1, 2):
            t0 = time.perf_counter()
            with open_client(workers=workers) as client:
                print(f"run {r + 1}, {workers} worker(s): LocalCluster started in {time.perf_counter() - t0:.1f} s")
                for name, spec in configs:
                    wall, cpu = timed_sweep(spec, client)
                    walls[name, workers] = min(walls.get((name, workers), float("inf")), wall)
                    cpus[name, workers] = min(cpus.get((name, workers), (float("inf"),)), cpu, key=sum)
                    print(f"  {name}: {wall:.1f} s wall, worker CPU {' + '.join(f'{c:.1f}' for c in cpu)} s",
                          flush=True)
    print(f"\nbest of {args.repeat}, cluster start excluded\n")
    print("| sweep | cases | 1 worker [s] | 2 workers [s] | speed-up 2 vs 1 | worker CPU on 1 [s] "
          "| worker CPU on 2 [s] | CPU on 2 / CPU on 1 |")
    print("|---|---|---|---|---|---|---|---|")
    for name, spec in configs:
        one, two = walls[name, 1], walls[name, 2]
        c1, c2 = cpus[name, 1], cpus[name, 2]
        print(f"| {name} | {spec.n_cases} | {one:.1f} | {two:.1f} | {one / two:.2f} | {sum(c1):.1f} "
              f"| {' + '.join(f'{c:.1f}' for c in c2)} | {sum(c2) / sum(c1):.2f} |")


if __name__ == "__main__":
    main()
