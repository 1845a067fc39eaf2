"""Cost of one ``fmi2DoStep`` of a C FMU (``build/fmus/c/<unit>.fmu``; default ArmPlant) and of its pythonfmu FMU
(``build/fmus/<unit>.fmu``), in a C host loop and in an FMPy loop; and the cost per step of the closed loop
exp2 (or ``--scenario``, e.g. exp2-estimation) in our master (:class:`cosim.master.CoSimulation`) with all-C FMUs
and with the pythonfmu FMUs.

Run: ``python bench/bench_c_fmus.py [--unit NAME] [--steps N] [--repeat R] [--scenario NAME] [--no-loop]``.
``--unit``: ArmPlant (its three torques in, its twelve outputs read) or Planar2Controller (the planar arm's
controller at a regular pose: its ten inputs in, its six outputs read). The C host is ``tests/fmi2_host.c``
(compiled here): per step it sets the unit's inputs, steps, and reads its outputs; the least of ``R`` runs is
printed (on a shared machine the least is the figure that measures the code), with the step alone (no set, no get)
too. The FMPy loop does the same through ``fmpy.fmi2.FMU2Slave``. The closed loop (the paper's arm; ``--no-loop``
leaves it out) runs its scenario for ``N`` steps and for 10 steps, in both algorithms and with both executors of
the master (the compiled stepping loop and the Python loop); the cost per step is the difference over the extra
steps (instantiation and initialisation cancel), the least of ``R`` runs. Nothing here is asserted.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from arm_app import build_c  # noqa: E402
from arm_app.build import ensure_built  # noqa: E402

OUTPUTS = [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)]
# unit -> (its inputs in the C host: "in" (the host's torque ramp) or name -> (A, B): A + B (n % 97); the same inputs
# in the FMPy loop (the ramps' A); the outputs read)
_PLANAR_INPUTS = {"q[1]": (0.4, 1e-3), "q[2]": (1.3, -1e-3), "qd[1]": (0.02, 1e-3), "qd[2]": (-0.01, 1e-3),
                  "p_ref[1]": (0.3961, 1e-4), "p_ref[2]": (0.6905, 1e-4), "v_ref[1]": (0.0, 1e-3),
                  "v_ref[2]": (0.0, -1e-3), "a_ref[1]": (0.0, 1e-2), "a_ref[2]": (0.0, 1e-2)}
UNITS = {
    "ArmPlant": ({f"tau[{i}]": "in" for i in (1, 2, 3)}, {"tau[1]": 10.0, "tau[2]": 400.0, "tau[3]": 90.0}, OUTPUTS),
    "Planar2Controller": (_PLANAR_INPUTS, {k: a for k, (a, _) in _PLANAR_INPUTS.items()},
                          [f"{b}[{i}]" for b in ("tau", "e", "u") for i in (1, 2)]),
}


def host(tmp: Path) -> Path:
    import fmpy

    out = tmp / "fmi2_host"
    subprocess.run([shutil.which("cc") or "gcc", "-O2", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o",
                    str(out), str(ROOT / "tests" / "fmi2_host.c"), "-ldl"], check=True)
    return out


def c_host_us(exe: Path, unzipped: Path, steps: int, repeat: int, io: bool, unit: str = "ArmPlant") -> float:
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    vr = {sv.get("name"): sv.get("valueReference") for sv in root.find("ModelVariables")}
    lib = unzipped / "binaries" / "linux64" / f"{root.find('CoSimulation').get('modelIdentifier')}.so"
    inputs, _, outputs = UNITS[unit]
    ramps = [f"u:{vr[n]}={a!r},{b!r}" for n, v in inputs.items() if v != "in" for a, b in (v,)]
    torques = [vr[n] for n, v in inputs.items() if v == "in"]
    args = [*([f"in:{','.join(torques)}"] if torques else []), *ramps, f"out:{','.join(vr[n] for n in outputs)}"] \
        if io else ramps
    best = float("inf")
    for _ in range(repeat):
        res = subprocess.run([str(exe), str(lib), root.get("guid"), (unzipped / "resources").as_uri(), str(steps),
                              "0.001", "bench", *args], capture_output=True, text=True, check=True)
        best = min(best, float(res.stdout) / 1000.0)
    return best


def fmpy_us(path: Path, tmp: Path, steps: int, repeat: int, unit: str = "ArmPlant") -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp / f"x_{path.parent.name}"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    _, values, outputs = UNITS[unit]
    tau, out, given = [vr[n] for n in values], [vr[n] for n in outputs], list(values.values())
    best = float("inf")
    for _ in range(repeat):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="bench")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t0 = time.perf_counter()
        for n in range(steps):
            fmu.setReal(tau, given)
            fmu.doStep(n * 1e-3, 1e-3)
            fmu.getReal(out)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
        fmu.terminate()
        fmu.freeInstance()
    return best


def closed_loop_us(c_fmus: dict | None, algorithm: str, executor: str, steps: int, repeat: int,
                   scenario: str = "exp2") -> float:
    """us per step of ``scenario`` in our master: all units C (``c_fmus``: their files by unit name) or pythonfmu
    (None)."""
    from cosim.master import CoSimulation
    from arm_app.scenarios import build_scenario
    from arm_app.systems import RECORD, scenario_system

    def run(n: int) -> float:
        sc = build_scenario(scenario, "mass", {"t_end": n * 1e-3})
        system = scenario_system(sc)
        if c_fmus is not None:
            system = scenario_system(sc, swap={u.name: c_fmus[u.fmu.stem] for u in system.units})
        sim = CoSimulation(system, sc.h, algorithm, record=RECORD, executor=executor)
        t0 = time.perf_counter()
        sim.run(sc.t_end)
        return time.perf_counter() - t0

    long = min(run(steps) for _ in range(repeat))
    short = min(run(10) for _ in range(repeat))
    return (long - short) / (steps - 10) * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="exp2", help="the closed loop's scenario (default exp2)")
    ap.add_argument("--unit", default="ArmPlant", help=f"the FMU whose doStep is timed: {', '.join(UNITS)}")
    ap.add_argument("--loop", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the closed loop (default: yes)")
    args = ap.parse_args(argv)
    from arm_app.scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        ap.error(f"--scenario must be one of {', '.join(SCENARIOS)}, got {args.scenario!r}")
    if args.steps < 1 or args.repeat < 1:
        ap.error("--steps and --repeat must be >= 1")
    if args.unit not in UNITS:
        ap.error(f"--unit must be one of {', '.join(UNITS)}, got {args.unit!r}")
    unit = args.unit
    py = ensure_built(names=[unit])[unit]
    c = build_c.ensure_built(names=[unit])[unit]
    with tempfile.TemporaryDirectory(prefix="bench_c_") as d:
        tmp = Path(d)
        exe = host(tmp)
        rows = []
        for label, path in ((f"C {unit}", c), (f"pythonfmu {unit}", py)):
            u = tmp / label.split()[0]
            zipfile.ZipFile(path).extractall(u)
            n = args.steps if label.startswith("C") else max(args.steps // 20, 100)
            rows.append((label, c_host_us(exe, u, n, args.repeat, False, unit),
                         c_host_us(exe, u, n, args.repeat, True, unit),
                         fmpy_us(path, tmp, max(n // 4, 100), args.repeat, unit)))
    print(f"us per fmi2DoStep, least of {args.repeat} runs")
    print(f"{'FMU':<28} {'C host, step':>14} {'C host, set+step+get':>22} {'FMPy, set+step+get':>20}")
    for label, bare, io, fm in rows:
        print(f"{label:<28} {bare:>14.3f} {io:>22.3f} {fm:>20.3f}")
    (_, cb, ci, cf), (_, pb, pi, pf) = rows
    print(f"ratio pythonfmu / C: {pb / cb:.0f}x (step), {pi / ci:.0f}x (C host, set+step+get), "
          f"{pf / cf:.1f}x (FMPy)")
    if not args.loop:
        return 0
    c_all = build_c.ensure_built()
    n_loop = max(args.steps // 4, 100)
    print(f"\nclosed loop {args.scenario} in our master, us per step ({n_loop} steps less 10, least of {args.repeat} "
          "runs)")
    print(f"{'FMUs':<12} {'algorithm':<14} {'native loop':>12} {'Python loop':>12}")
    for label, fmus, n in (("all C", c_all, n_loop), ("pythonfmu", None, max(n_loop // 5, 100))):
        for algorithm in ("gauss-seidel", "jacobi"):
            native, python = (closed_loop_us(fmus, algorithm, ex, n, args.repeat, args.scenario)
                              for ex in ("native", "python"))
            print(f"{label:<12} {algorithm:<14} {native:>12.2f} {python:>12.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
