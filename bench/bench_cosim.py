"""exp2 through the FMPy master against the direct simulation, ecos and libcosim on the same FMUs.

Run: ``make bench`` or ``python bench/bench_cosim.py [--repeat N] [--scenario exp2]``.

Every run is a fresh child process of this script (the same conditions for every
master), timed inside the child around the simulation only (start-up and FMU
loading excluded, set-up and teardown of the run included). Each child reports
wall time, CPU time of the whole process (all threads) and the peak of Python's
traced memory. ecos and libcosim step the FMUs on parallel threads that fight
over Python's GIL, so both are measured as they come and pinned to one core
(``os.sched_setaffinity``, as ``taskset -c 0``); the ratios are from this one
run. The floor of pythonfmu's per-call cost is measured on a trivial FMU in the
same run. Nothing is asserted: the figures depend on the machine.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TRIVIAL_SLAVE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class BenchTrivial(Fmi2Slave):
        """y = u; doStep does nothing."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.u = 0.0
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        getter=lambda: self.u))

        def do_step(self, current_time, step_size):
            return True
''')


# ---------------------------------------------------------------------- child side
def _child(spec: dict) -> dict:
    """Run one measurement in this process and return its figures."""
    import tracemalloc

    if spec.get("pin"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    kind = spec["kind"]
    if kind == "trivial":
        return _trivial(spec)
    from cosim.scenarios import build_scenario

    sc = build_scenario(spec["scenario"], "mass")
    run = _runner(kind, spec, sc)
    best = None
    for _ in range(spec["repeat"]):
        w0, c0 = time.perf_counter(), time.process_time()
        rows = run()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if best is None or wall < best["wall"]:
            best = dict(wall=wall, cpu=cpu, rows=rows)
    # memory in a run of its own: tracing every allocation slows Python down many times
    tracemalloc.start()
    run()
    best["peak"] = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    best["steps"] = sc.n_steps
    return best


def _runner(kind: str, spec: dict, sc):
    from cosim.build import ensure_built

    if kind == "direct":
        from cosim.direct import simulate_direct

        return lambda: len(simulate_direct(sc))
    fmus = ensure_built()
    if kind in ("gauss-seidel", "jacobi"):
        from cosim.systems import scenario_system, simulate_fmus

        system = scenario_system(sc, fmus)
        return lambda: len(simulate_fmus(sc, kind, system))
    ssp = Path(spec["ssp"])
    if kind == "ecos":
        from ecospy.EcosSimulation import EcosSimulation

        def run():
            sim = EcosSimulation(step_size=sc.h, ssp_path=str(ssp))
            try:
                sim.init(parameter_set="scenario")
                sim.step(sc.n_steps)
                sim.terminate()
            finally:
                sim.free()
            return sc.n_steps + 1
        return run
    if kind == "libcosim":
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

        log_output_level(CosimLogLevel.ERROR)

        def run():
            ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(sc.h * 1e9)))
            ex.simulate_until(int(round(sc.t_end * 1e9)))
            return sc.n_steps + 1
        return run
    raise ValueError(f"unknown measurement {kind!r}")


def _trivial(spec: dict) -> dict:
    """Cost of one FMI call into a pythonfmu FMU that does nothing (getReal, setReal, doStep)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = spec["fmu"]
    md = read_model_description(path)
    unzipdir = extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="trivial")
    n = spec["calls"]
    out = {}
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        calls = {"getReal": lambda: fmu.getReal([vr["y"]]),
                 "setReal": lambda: fmu.setReal([vr["u"]], [1.0]),
                 "doStep": None}
        for name, call in calls.items():
            best = best_cpu = float("inf")
            for _ in range(spec["repeat"]):
                t0, c0 = time.perf_counter(), time.process_time()
                if call is None:
                    for k in range(n):
                        fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
                else:
                    for _k in range(n):
                        call()
                best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
                if call is None:        # the FMU's time goes on: one fresh run per repeat
                    fmu.terminate()
                    fmu.reset()
                    fmu.setupExperiment(startTime=0.0)
                    fmu.enterInitializationMode()
                    fmu.exitInitializationMode()
            out[name], out[f"{name} CPU"] = best / n, best_cpu / n
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return out


# ---------------------------------------------------------------------- parent side
def measure(spec: dict) -> dict | None:
    """Run ``spec`` in a child process; None (with the reason printed) if it failed."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], capture_output=True,
                          text=True, env=env, cwd=ROOT, check=False)
    if proc.returncode != 0:
        print(f"{spec['kind']}{' pinned' if spec.get('pin') else ''}: not measured "
              f"(exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:] or ''}")
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def build_trivial(dest: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    src = dest / "bench_trivial_slave.py"
    src.write_text(TRIVIAL_SLAVE)
    return Path(FmuBuilder.build_FMU(src, dest=dest))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement; the fastest is reported")
    ap.add_argument("--scenario", default="exp2", choices=("exp1", "exp2", "exp2-integral"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(json.loads(args.child))))
        return

    from cosim.build import ensure_built
    from cosim.scenarios import build_scenario
    from cosim.systems import export_ssp

    sc = build_scenario(args.scenario, "mass")
    fmus = ensure_built()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as d:
        ssp = export_ssp(sc, Path(d) / "bench.ssp", fmus)
        trivial = measure(dict(kind="trivial", fmu=str(build_trivial(Path(d))), calls=20000, repeat=args.repeat))
        base = dict(scenario=args.scenario, repeat=args.repeat, ssp=str(ssp))
        for label, kind, pin in (("direct simulation", "direct", False),
                                 ("ours, gauss-seidel", "gauss-seidel", False),
                                 ("ours, jacobi", "jacobi", False),
                                 ("ecos, jacobi", "ecos", False),
                                 ("ecos, jacobi, pinned", "ecos", True),
                                 ("libcosim, jacobi", "libcosim", False),
                                 ("libcosim, jacobi, pinned", "libcosim", True)):
            r = measure(dict(base, kind=kind, pin=pin))
            if r is not None:
                rows[label] = r
    n = sc.n_steps
    print(f"{args.scenario}: {n} steps of {sc.h * 1e3:g} ms, {sc.t_end:g} s simulated; fastest of "
          f"{args.repeat}, each master in a fresh process; CPU = all threads of that process")
    print(f"{'run':<28}{'wall [s]':>9}{'us/step':>9}{'CPU us/step':>13}{'x real time':>13}{'B/step':>9}")
    for label, r in rows.items():
        print(f"{label:<28}{r['wall']:>9.3f}{r['wall'] / n * 1e6:>9.1f}{r['cpu'] / n * 1e6:>13.1f}"
              f"{sc.t_end / r['wall']:>13.1f}{r['peak'] / r['rows']:>9.0f}")
    print("B/step: peak of Python's traced memory during the run per recorded step (target <= 200, "
          "one copy of the result)")

    def us(label, key="wall"):
        return rows[label][key] / n * 1e6 if label in rows else None

    d, gs, jac = us("direct simulation"), us("ours, gauss-seidel"), us("ours, jacobi")
    if trivial:
        floor = {k: v * 1e6 for k, v in trivial.items()}
        print("pythonfmu floor, trivial FMU in FMPy [us/call]: "
              + ", ".join(f"{k} {v:.2f}" for k, v in floor.items()))
        calls = 8   # per step: 3 doStep, 3 getReal (plant, trajectory, controller), 2 setReal
        for key, suffix in (("wall", ""), ("cpu", " CPU")):
            # the floor of this step's 8 calls: 3 getReal, 2 setReal, 3 doStep of the trivial FMU
            base = 3 * floor["getReal" + suffix] + 2 * floor["setReal" + suffix] + 3 * floor["doStep" + suffix]
            for label in ("ours, gauss-seidel", "ours, jacobi"):
                c, w = us(label, key), us("direct simulation", key)
                if c is not None and w is not None:
                    print(f"overhead per FMI call ({key}), {label[6:]}: ({c:.1f} - {w:.1f}) / {calls} = "
                          f"{(c - w) / calls:.2f} us, of which pythonfmu's floor {base / calls:.2f}: "
                          f"{(c - w - base) / calls:.2f} us above it (target <= 2; the units' work taken as "
                          "the direct simulation's)")
    if gs is not None and d is not None:
        print(f"co-simulation / direct: gauss-seidel {gs / d:.2f}, jacobi {jac / d:.2f}")
    for other, target in (("ecos, jacobi, pinned", 0.5), ("libcosim, jacobi, pinned", 0.35),
                          ("ecos, jacobi", None), ("libcosim, jacobi", None)):
        o = us(other)
        if o is not None and jac is not None:
            t = f"  (target <= {target})" if target else ""
            print(f"ours (jacobi) / {other}: {jac / o:.2f}{t}")


if __name__ == "__main__":
    main()
