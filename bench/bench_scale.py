"""Scale: cost per step and peak memory of exp2 at 4,000, 40,000 and 400,000 steps of 1 ms.

Run: ``python bench/bench_scale.py [--markdown] [--sizes 4000 40000 400000]``.

Each figure is one fresh child process of this script (the direct simulation, the FMU
master with Gauss-Seidel, with Jacobi). The child builds the scenario, loads what the
run needs with a 10-step warm-up run, then times the run: wall and CPU time per step
(``time.process_time``, the fastest of 3 runs up to 40,000 steps, one run above), and
the growth of the process's peak resident memory over the warm-up's
(``resource.getrusage(...).ru_maxrss``, no tracing: the run is not slowed). Two
results are measured: in memory (the API's default, :class:`cosim.results.MemoryRecorder`:
one preallocated copy, 176 B per row of 22 doubles) and streamed to a CSV file
(:class:`cosim.results.ResultWriter`, as ``python -m cosim run`` does: a 4,096-row
buffer, memory independent of the number of steps). Nothing is asserted: the figures
depend on the machine (a shared one gives noisy times; its least is the figure).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("direct", "gauss-seidel", "jacobi")
SINKS = ("memory", "csv")


def _child(spec: dict) -> dict:
    """Run one measurement in this process and return its figures."""
    from arm_app.build import ensure_built
    from arm_app.direct import simulate_direct
    from cosim.results import ResultWriter
    from arm_app.scenarios import build_scenario
    from arm_app.systems import scenario_system, simulate_fmus

    kind, n, sink = spec["kind"], spec["steps"], spec["sink"]
    sc = build_scenario("exp2", "mass", {"t_end": n * 1e-3})
    warm = build_scenario("exp2", "mass", {"t_end": 0.01})
    system = scenario_system(sc, ensure_built()) if kind != "direct" else None

    def run(scenario, out: Path | None):
        observers = None if out is None else [ResultWriter(out)]
        if kind == "direct":
            return simulate_direct(scenario, observers=observers)
        return simulate_fmus(scenario, kind, system, observers=observers)

    with tempfile.TemporaryDirectory(prefix="bench_scale_") as d:
        out = Path(d) / "exp2.csv" if sink == "csv" else None
        run(warm, out)
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        wall = cpu = float("inf")
        for _ in range(spec["repeat"]):
            w0, c0 = time.perf_counter(), time.process_time()
            result = run(sc, out)
            wall, cpu = min(wall, time.perf_counter() - w0), min(cpu, time.process_time() - c0)
            del result
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return dict(wall=wall, cpu=cpu, steps=sc.n_steps, growth_kib=peak - base, peak_kib=peak)


def measure(spec: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True, text=True,
                          env=env, cwd=ROOT, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4000, 40000, 400000], help="steps of 1 ms")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table (for docs/cosim.md)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(json.loads(args.child))))
        return 0
    rows = []
    for kind in KINDS:
        for sink in SINKS:
            for n in args.sizes:
                r = measure(dict(kind=kind, steps=n, sink=sink, repeat=3 if n <= 40000 else 1))
                rows.append((kind, sink, n, r))
                print(f"{kind:<13} {sink:<7} {n:>7} steps: {r['wall'] / n * 1e6:7.1f} µs/step wall, "
                      f"{r['cpu'] / n * 1e6:7.1f} CPU; peak RSS {r['peak_kib'] / 1024:7.1f} MiB "
                      f"(+{r['growth_kib'] / 1024:.1f} MiB during the run)", flush=True)
    if args.markdown:
        print()
        cpu_head = " | ".join(f"µs/step (CPU), {n:,} steps" for n in args.sizes)
        mem_head = " | ".join(f"peak RSS growth [MiB], {n:,} steps" for n in args.sizes)
        print(f"| run | result | {cpu_head} | {mem_head} |")
        print("|---|---|" + "---|" * 2 * len(args.sizes))
        for kind in KINDS:
            for sink in SINKS:
                mine = [r for k, s, _, r in rows if k == kind and s == sink]
                cpu = " | ".join(f"{r['cpu'] / r['steps'] * 1e6:.1f}" for r in mine)
                mem = " | ".join(f"{r['growth_kib'] / 1024:.1f}" for r in mine)
                print(f"| {kind} | {'in memory' if sink == 'memory' else 'streamed to CSV'} | {cpu} | {mem} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
