"""Cost of the FMI 3.0 C ArmPlant (``build/fmus/fmi3/ArmPlant.fmu``) beside the FMI 2.0 C ArmPlant, in FMPy
and in the master.

Run: ``python bench/bench_fmi3.py [--steps N] [--repeat R]``. Per step through FMPy: set the torques, step, read
the twelve outputs (FMI 3.0: one ``fmi3SetFloat64`` of ``tau`` and one ``fmi3GetFloat64`` of ``q, qd, p, v``;
FMI 2.0: one ``fmi2SetReal`` of three and one ``fmi2GetReal`` of twelve), and the step alone. Then the wall time
of exp2 (4,000 steps) through ``cosim.master`` with the FMI 2.0 units and with the FMI 3.0 plant in their place.
The least of ``R`` runs is printed (on a shared machine the least is the figure that measures the code). Nothing
here is asserted.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arm_app import build_c, build_fmi3  # noqa: E402
from arm_app.build import ensure_built  # noqa: E402

OUTPUTS = [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)]
TAU = [10.0, 300.0, 50.0]


def fmpy_us(path: Path, tmp: Path, steps: int, repeat: int, io: bool) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp / f"x_{path.parent.name}_{io}"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmi3 = md.fmiVersion.startswith("3")
    best = float("inf")
    for _ in range(repeat):
        cls = FMU3Slave if fmi3 else FMU2Slave
        fmu = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
        fmu.instantiate()
        if fmi3:
            fmu.enterInitializationMode(startTime=0.0)
            tau, out = [vr["tau"]], [vr[n] for n in ("q", "qd", "p", "v")]
            set_, get = partial(fmu.setFloat64, tau, TAU), partial(fmu.getFloat64, out, 12)
        else:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            tau, out = [vr[f"tau[{i}]"] for i in (1, 2, 3)], [vr[n] for n in OUTPUTS]
            set_, get = partial(fmu.setReal, tau, TAU), partial(fmu.getReal, out)
        fmu.exitInitializationMode()
        t0 = time.perf_counter()
        for n in range(steps):
            if io:
                set_()
            fmu.doStep(n * 1e-3, 1e-3)
            if io:
                get()
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
        fmu.terminate()
        fmu.freeInstance()
    return best


def master_s(repeat: int, plant: Path | None) -> tuple[float, str]:
    from cosim.master import CoSimulation
    from arm_app.scenarios import build_scenario
    from arm_app.systems import RECORD, scenario_system

    sc = build_scenario("exp2")
    best, by = float("inf"), ""
    for _ in range(repeat):
        system = scenario_system(sc, swap={"plant": plant} if plant else None)
        sim = CoSimulation(system, sc.h, "gauss-seidel", record=RECORD)
        t0 = time.perf_counter()
        sim.run(sc.t_end)
        best, by = min(best, time.perf_counter() - t0), sim.executed_by
    return best, by


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    ensure_built()
    c2, c3 = build_c.ensure_built()["ArmPlant"], build_fmi3.ensure_built()["ArmPlant"]
    with tempfile.TemporaryDirectory() as d:
        print("| FMU | FMPy, step | FMPy, set + step + get (12 values) |")
        print("|---|---|---|")
        for label, path in (("C ArmPlant, FMI 2.0", c2), ("C ArmPlant, FMI 3.0", c3)):
            alone = fmpy_us(path, Path(d), args.steps, args.repeat, False)
            io = fmpy_us(path, Path(d), args.steps, args.repeat, True)
            print(f"| {label} | {alone:.1f} µs | {io:.1f} µs |")
    print()
    print("| exp2 through cosim.master (Gauss-Seidel, 4,000 steps) | wall time | loop |")
    print("|---|---|---|")
    for label, plant in (("FMI 2.0 units", None), ("FMI 3.0 C plant, FMI 2.0 controller and trajectory", c3)):
        s, by = master_s(args.repeat, plant)
        print(f"| {label} | {s:.2f} s | {by} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
