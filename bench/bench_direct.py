"""Cost of the direct simulation per 1 ms step and its real-time factor (exp1, exp2).

Run: ``make bench`` or ``python bench/bench_direct.py [--repeat N]``. Prints
figures from this one run; nothing here is asserted.
"""
from __future__ import annotations

import argparse
import time

from cosim.direct import simulate_direct
from cosim.scenarios import build_scenario


def measure(name: str, payload: str, repeat: int) -> tuple[float, float, int]:
    sc = build_scenario(name, payload)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate_direct(sc)
        best = min(best, time.perf_counter() - t0)
    return best, sc.t_end, sc.n_steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5, help="runs per scenario; the best is reported")
    args = ap.parse_args(argv)
    print(f"{'scenario':<16}{'steps':>7}{'wall [s]':>10}{'us/step':>10}{'x real time':>13}")
    for name, payload in (("exp1", "mass"), ("exp2", "mass"), ("exp2-integral", "mass")):
        wall, t_end, n = measure(name, payload, args.repeat)
        print(f"{name:<16}{n:>7}{wall:>10.3f}{wall / n * 1e6:>10.1f}{t_end / wall:>13.1f}")


if __name__ == "__main__":
    main()
