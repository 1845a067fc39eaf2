"""End to end, writing included: the marginal cost per step of ``python -m cosim run exp2``.

Each configuration runs as its own process with ``t_end = 0.01 s`` (10 steps) and
``t_end = 40 s`` (40,000 steps); the difference of the two, divided by the 39,990
extra steps, is the cost of one more step with start-up (imports, FMU loading)
cancelled. Printed: the minimum over ``--repeat`` runs of the wall time and of the
CPU time (user + system of the child, which counts pyarrow's writer threads too).
Then the writing alone, in this process: :func:`cosim.results.write_result` of
the 40,001-row direct result of exp2, µs per row, CSV and Parquet.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"direct": ["--master", "direct"],
           "fmpy, gauss-seidel": ["--master", "fmpy", "--algorithm", "gauss-seidel"],
           "fmpy, jacobi": ["--master", "fmpy", "--algorithm", "jacobi"]}
T_SHORT, T_LONG, H = 0.01, 40.0, 1e-3


def run_once(args: list[str], t_end: float, out: str) -> tuple[float, float]:
    """(wall, CPU) seconds of one ``python -m cosim run`` process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim", "run", "exp2", *args, "--set", f"t_end={t_end}", "--out", out],
                   check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def writing_alone(repeat: int) -> None:
    from arm_app.direct import simulate_direct
    from cosim.results import read_result, write_result
    from arm_app.scenarios import build_scenario

    r = simulate_direct(build_scenario("exp2", "mass", {"t_end": T_LONG}))
    with tempfile.TemporaryDirectory() as out:
        for fmt in ("csv", "parquet"):
            best = float("inf")
            for _ in range(repeat):
                t0 = time.perf_counter()
                path = write_result(Path(out) / f"exp2.{fmt}", r, fmt)
                best = min(best, time.perf_counter() - t0)
            back = read_result(path)
            exact = all((back[n].view("u8") == r[n].view("u8")).all() for n in r.dtype.names)
            print(f"write_result, {fmt}: {best / len(r) * 1e6:.2f} µs/row ({len(r)} rows, "
                  f"{path.stat().st_size / len(r):.0f} B/row, read back bit-exact: {exact})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--format", choices=("csv", "parquet"), default="csv")
    ap.add_argument("--only", choices=tuple(CONFIGS), action="append", help="run only these configurations")
    args = ap.parse_args(argv)
    steps = round((T_LONG - T_SHORT) / H)
    print(f"marginal cost per step of `python -m cosim run exp2 --format {args.format}` "
          f"(t_end {T_LONG:g} s minus {T_SHORT:g} s, min of {args.repeat}):")
    print("| run | wall 0.01 s [s] | wall 40 s [s] | µs/step (wall) | µs/step (CPU) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as out:
        for name in args.only or CONFIGS:
            cfg = CONFIGS[name] + ([] if args.format == "csv" else ["--format", args.format])
            short = [run_once(cfg, T_SHORT, out) for _ in range(args.repeat)]
            long = [run_once(cfg, T_LONG, out) for _ in range(args.repeat)]
            ws, wl = min(w for w, _ in short), min(w for w, _ in long)
            cs, cl = min(c for _, c in short), min(c for _, c in long)
            print(f"| {name} | {ws:.2f} | {wl:.2f} | {(wl - ws) / steps * 1e6:.1f} | {(cl - cs) / steps * 1e6:.1f} |")
    writing_alone(args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
