"""exp2 through the FMPy master against the direct simulation, ecos and libcosim on the same FMUs.

Run: ``make bench`` or ``python bench/bench_cosim.py [--repeat N] [--scenario exp2]``.
Prints wall times (best of N, set-up and teardown included, as a user sees them) and
their ratios from this one run. Nothing is asserted: the figures depend on the machine.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from cosim.build import ensure_built
from cosim.direct import simulate_direct
from cosim.scenarios import build_scenario
from cosim.systems import export_ssp, scenario_system, simulate_fmus


def best(fn, repeat):
    t = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def run_ecos(ssp, sc):
    from ecospy.EcosSimulation import EcosSimulation

    sim = EcosSimulation(step_size=sc.h, ssp_path=str(ssp))
    sim.init(parameter_set="scenario")
    sim.step(sc.n_steps)
    sim.terminate()
    sim.free()


def run_libcosim(ssp, sc):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(sc.h * 1e9)))
    ex.simulate_until(int(round(sc.t_end * 1e9)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenario", default="exp2", choices=("exp1", "exp2", "exp2-integral"))
    args = ap.parse_args(argv)
    sc = build_scenario(args.scenario, "mass")
    fmus = ensure_built()
    system = scenario_system(sc, fmus)
    rows = {"direct simulation": best(lambda: simulate_direct(sc), args.repeat),
            "FMPy master, gauss-seidel": best(lambda: simulate_fmus(sc, "gauss-seidel", system), args.repeat),
            "FMPy master, jacobi": best(lambda: simulate_fmus(sc, "jacobi", system), args.repeat)}
    with tempfile.TemporaryDirectory() as d:
        ssp = export_ssp(sc, Path(d) / "bench.ssp", fmus)
        for label, fn in (("ecos (ecospy API), jacobi", run_ecos), ("libcosim (libcosimpy), jacobi", run_libcosim)):
            try:
                rows[label] = best(lambda: fn(ssp, sc), args.repeat)
            except ImportError as exc:
                print(f"{label}: not measured ({exc})")
    print(f"{args.scenario}: {sc.n_steps} steps of {sc.h * 1e3:g} ms, {sc.t_end:g} s simulated, best of {args.repeat}")
    print(f"{'run':<32}{'wall [s]':>10}{'us/step':>10}{'x real time':>13}")
    for label, wall in rows.items():
        print(f"{label:<32}{wall:>10.3f}{wall / sc.n_steps * 1e6:>10.1f}{sc.t_end / wall:>13.1f}")
    d, gs, jac = rows["direct simulation"], rows["FMPy master, gauss-seidel"], rows["FMPy master, jacobi"]
    print(f"co-simulation / direct (gauss-seidel): {gs / d:.2f}  (target <= 2)")
    if "ecos (ecospy API), jacobi" in rows:
        print(f"our jacobi / ecos jacobi: {jac / rows['ecos (ecospy API), jacobi']:.2f}  (target <= 1.5)")
    if "libcosim (libcosimpy), jacobi" in rows:
        print(f"our jacobi / libcosim jacobi: {jac / rows['libcosim (libcosimpy), jacobi']:.2f}")
    print(f"co-simulation real-time factor (gauss-seidel): {sc.t_end / gs:.1f}  (target >= 10)")


if __name__ == "__main__":
    main()
