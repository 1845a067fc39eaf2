"""Cost of the direct simulation per 1 ms step and its real-time factor (exp1, exp2).

Run: ``make bench`` or ``python bench/bench_direct.py [--repeat N]``. Prints the least wall
and CPU time of ``N`` runs (on a shared machine the least is the figure that measures the
code; CPU time leaves out the time the process waited). Nothing here is asserted.
"""
from __future__ import annotations

import argparse
import time

from cosim.direct import simulate_direct
from cosim.scenarios import build_scenario


def measure(name: str, payload: str, repeat: int) -> tuple[float, float, float, int]:
    """Least wall and CPU time of ``repeat`` runs, the simulated time and the number of steps."""
    sc = build_scenario(name, payload)
    wall = cpu = float("inf")
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        simulate_direct(sc)
        wall, cpu = min(wall, time.perf_counter() - w), min(cpu, time.process_time() - c)
    return wall, cpu, sc.t_end, sc.n_steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=10, help="runs per scenario; the best is reported")
    args = ap.parse_args(argv)
    print(f"{'scenario':<16}{'steps':>7}{'wall [s]':>10}{'us/step':>10}{'CPU us/step':>13}{'x real time':>13}")
    for name, payload in (("exp1", "mass"), ("exp2", "mass"), ("exp2-integral", "mass")):
        wall, cpu, t_end, n = measure(name, payload, args.repeat)
        print(f"{name:<16}{n:>7}{wall:>10.3f}{wall / n * 1e6:>10.1f}{cpu / n * 1e6:>13.1f}{t_end / wall:>13.1f}")


if __name__ == "__main__":
    main()
