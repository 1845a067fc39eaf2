"""The sweep engine from Python: which integral gain in z holds an unknown payload best?

exp2-integral with the task-space controller, its K_I in z on a grid (the paper's -350, the rule
g^2 / (5 g_vel) = -141, and a weaker -50), each against the same 8 payloads drawn from U(0, 30) kg.
Run: ``python examples/sweep_api.py [--out DIR] [--workers N]`` (about 10 s on 2 workers).
"""
from __future__ import annotations

import argparse

import numpy as np

from arm_app.sweep import read_results, run_sweep
from arm_app.sweep_spec import Parameter, SweepSpec, check_spec


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="results/sweep_api")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    spec = check_spec(SweepSpec(
        "exp2-integral",
        (Parameter("controller.K_I[3]", "grid", (-350.0, -141.0, -50.0)),
         Parameter("plant.m_load", "uniform", (0.0, 30.0))),
        samples=8, seed=11, settle_from=3.0, metrics=("max_deviation", "settling_time")))
    report = run_sweep(spec, args.out, workers=args.workers)
    rows = read_results(args.out).to_pylist()
    print(f"{report.n_run} cases in {report.wall_s:.1f} s ({report.n_failed} failed) -> {report.out}")
    print("K_I[3]   median / worst largest deviation for t >= 3 s [mm]")
    table = {}
    for k_i in (-350.0, -141.0, -50.0):
        late = np.array([r["late_dev_norm"] for r in rows if r["controller.K_I[3]"] == k_i and not r["failed"]])
        table[k_i] = (float(np.median(late)), float(late.max()))
        print(f"{k_i:7.0f}  {table[k_i][0] * 1e3:8.1f} / {table[k_i][1] * 1e3:8.1f}")
    return table


if __name__ == "__main__":
    main()
