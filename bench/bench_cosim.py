"""exp2 through the FMPy master against the direct simulation, ecos and libcosim on the same FMUs.

Run: ``make bench`` or ``python bench/bench_cosim.py [--repeat N] [--rounds R] [--scenario exp2] [--fmus c]``.

``--fmus c`` runs every master on the C FMUs (``build/fmus/c``) instead of the pythonfmu ones, our master pinned
too, and prints the ratios of ours (both algorithms, both executors) to ecos and libcosim, pinned and unpinned,
from the same run; the pythonfmu-only figures (the trivial FMU's floor, the units' Python cores, ecos's calls
counted in pythonfmu's slaves) are left out there.

Every run is a fresh child process of this script (the same conditions for every
master), timed inside the child around the simulation only (imports excluded).
Each child runs the scenario and the same scenario cut to 10 steps: the cost per
step is the difference of the two over the extra steps, so that a run's set-up
(FMU instantiation included, which is reported on its own) cancels. Each child
reports wall time, CPU time of the whole process (all threads) and the peak of
Python's traced memory. Our master runs with both of its executors: the compiled
stepping loop (``native``, the default where a C compiler is) and the Python
loop. ecos and libcosim step the FMUs on parallel threads that fight over
Python's GIL, so both are measured as they come and pinned to one core
(``os.sched_setaffinity``, as ``taskset -c 0``); the ratios are from this one
run. pythonfmu's per-call floor is measured on a trivial FMU in the same run,
called as our master calls an FMU (the library's bare ctypes function) and
through FMPy's ``FMU2Slave`` methods.

Our master and ecos (pinned, Jacobi) also step the trivial chain :data:`CHAIN`
of three trivial FMUs, whose exchange under our master is the same 8 calls per
step as exp2's and no work: our figure divided by 8 is pythonfmu's floor per call as our compiled
loop calls it, and ecos's figure less ours is ecos's own cost on FMUs that do
nothing. How many FMI calls of each kind ecos makes per step on the scenario is
counted in a child of its own, on exp2 and on the chain (:func:`ecos_calls`).

The overhead per FMI call is (co-simulation - units' work) / 8 calls per step,
printed beside that floor. The units' work is measured in the same run, in a
child of its own with the same long-minus-short scheme (:func:`units_work`):
what the cores of the three units compute per exchange step, called through
their public methods in one process, without FMI and without recording: the
trajectory's ``evaluate``, the plant's tip outputs and ``step``, the controller's
``output`` and ``advance``, and, under Jacobi, the controller's second law
evaluation where its state moved (none on exp2). Its runs are short (about
25 ms), so it is measured five times as often as the others; no memory is
reported for it. The same overhead with the direct simulation's cost per step as the
work (its own loop and recording; the tip position from ``plant.tip()``) is
printed too, labelled as such. Nothing is asserted: the figures depend on the
machine.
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
SHORT = 10          # steps of the short run whose time is subtracted
MEMORY = 10         # the run whose memory growth per step is reported is this many times the scenario
CALLS = 8           # FMI calls per step: 3 doStep, 3 getReal (plant, trajectory, controller), 2 setReal
# the trivial chain a.y -> b.u, b.y -> c.u of three trivial FMUs, c.y recorded: the same 8 calls per step
CHAIN = (("a", "y", "b", "u"), ("b", "y", "c", "u"))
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
    if kind == "ecos-calls":
        return ecos_calls(spec)
    from arm_app.scenarios import build_scenario

    sc = build_scenario(spec["scenario"], "mass")
    short = build_scenario(spec["scenario"], "mass", {"t_end": SHORT * sc.h})
    runs = {"long": _runner(kind, spec, sc), "short": _runner(kind, spec, short)}
    best: dict = {}
    for _ in range(spec["repeat"]):
        for length, run in runs.items():
            w0, c0 = time.perf_counter(), time.process_time()
            rows = run()
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            if length not in best or wall < best[length]["wall"]:
                best[length] = dict(wall=wall, cpu=cpu, rows=rows)
    long, brief = best["long"], best["short"]
    extra = sc.n_steps - short.n_steps
    out = dict(wall=long["wall"], rows=long["rows"], steps=sc.n_steps, setup=brief["wall"],
               step=(long["wall"] - brief["wall"]) / extra, step_cpu=(long["cpu"] - brief["cpu"]) / extra)
    if kind == "work":              # records nothing: no memory to report
        return out
    # memory in runs of their own (tracing every allocation slows Python down many times): the peak of
    # the run, and the growth per extra recorded step from the short run to one MEMORY times as long as
    # the scenario (set-up cancels, and a one-off allocation of the interpreter, such as its table of
    # interned strings growing by about 1 MB in whichever run it happens, counts little)
    memory = build_scenario(spec["scenario"], "mass", {"t_end": MEMORY * sc.t_end})
    peaks = {}
    for length, run in (("short", runs["short"]), ("long", runs["long"]), ("memory", _runner(kind, spec, memory))):
        tracemalloc.start()
        run()
        peaks[length] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    out["peak"] = peaks["long"]
    out["peak_step"] = (peaks["memory"] - peaks["short"]) / (memory.n_steps - short.n_steps)
    return out


def unit_fmus(which: str) -> dict:
    """The units' FMU files by name: the pythonfmu ones (``python``), or the C ones where a unit has one (``c``)."""
    from arm_app import build_c
    from arm_app.build import OUT, ensure_built

    fmus = ensure_built()
    if which == "c":
        c = build_c.ensure_built(OUT / "c")
        missing = sorted({"ArmPlant", "TaskTrajectory", "TaskSpaceController"} - set(c))
        if missing:
            raise SystemExit(f"--fmus c: no C FMU of {', '.join(missing)} (python build_fmus.py builds them)")
        fmus.update(c)
    return fmus


def _runner(kind: str, spec: dict, sc):

    if kind == "direct":
        from arm_app.direct import simulate_direct

        return lambda: len(simulate_direct(sc))
    if kind == "work":
        return lambda: units_work(sc, spec["algorithm"])
    chain = spec.get("chain")          # the trivial FMU's file: run the trivial chain instead of the scenario
    fmus = unit_fmus(spec.get("fmus", "python"))
    if kind in ("gauss-seidel", "jacobi"):
        from cosim.master import CoSimulation
        from arm_app.systems import RECORD, scenario_system

        system = trivial_chain(chain) if chain else scenario_system(sc, fmus)
        record = ["c.y"] if chain else RECORD

        def run():
            sim = CoSimulation(system, sc.h, kind, record=record, executor=spec["executor"])
            rows = len(sim.run(sc.t_end))
            assert sim.executed_by == spec["executor"]
            return rows
        return run
    # one SSP per length: its DefaultExperiment ends the run
    ssp = spec["chain_ssp" if chain else "ssp"][str(sc.n_steps)]
    if kind == "ecos":
        from ecospy.EcosSimulation import EcosSimulation

        def run():
            sim = EcosSimulation(step_size=sc.h, ssp_path=ssp)
            try:
                sim.init(parameter_set=None if chain else "scenario")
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
            ex = CosimExecution.from_ssp_file(ssp, step_size=int(round(sc.h * 1e9)))
            ex.simulate_until(int(round(sc.t_end * 1e9)))
            return sc.n_steps + 1
        return run
    raise ValueError(f"unknown measurement {kind!r}")


def trivial_chain(fmu: str):
    """The :data:`CHAIN` of three instances of the trivial FMU ``fmu`` (a :class:`cosim.master.System`)."""
    from cosim.master import Connection, System, Unit

    return System(units=tuple(Unit(name, Path(fmu)) for name in "abc"),
                  connections=tuple(Connection(*c) for c in CHAIN))


ECOS_COUNTED = {"do_step": "doStep", "get_real": "getReal", "set_real": "setReal", "get_integer": "getInteger",
                "set_integer": "setInteger", "get_boolean": "getBoolean", "set_boolean": "setBoolean"}


def ecos_calls(spec: dict, steps: int = 100) -> dict:
    """The FMI calls ecos makes per step on the scenario's SSP, or on the trivial chain's with ``spec["chain"]``.

    Returns
    -------
    dict
        ``{"<model> <call>": calls per step}``, counted in the slaves: the methods of pythonfmu's ``Fmi2Slave``
        and of every class derived from it (``fmu_common.slave.SlaveBase``, the trivial FMU's), wrapped after
        ``init`` (ecos steps on several threads; the GIL makes each count one step of Python).
    """
    import collections

    from ecospy.EcosSimulation import EcosSimulation
    from pythonfmu import Fmi2Slave

    from arm_app.scenarios import build_scenario

    sc = build_scenario(spec["scenario"], "mass")
    chain = spec.get("chain")
    counts: collections.Counter = collections.Counter()
    sim = EcosSimulation(step_size=sc.h, ssp_path=spec["chain_ssp" if chain else "ssp"][str(sc.n_steps)])
    try:
        sim.init(parameter_set=None if chain else "scenario")

        def counting(method, call):
            def counted(self, *args):
                counts[type(self).__name__, call] += 1
                return method(self, *args)
            return counted
        classes, todo = [], [Fmi2Slave]                         # and every slave class the FMUs defined
        while todo:
            classes.append(todo.pop())
            todo += classes[-1].__subclasses__()
        for cls in classes:
            for name, call in ECOS_COUNTED.items():
                if name in vars(cls):                           # none of these calls its base class's
                    setattr(cls, name, counting(vars(cls)[name], call))
        sim.step(steps)
        sim.terminate()
    finally:
        sim.free()
    return {f"{model} {call}": n / steps for (model, call), n in sorted(counts.items())}


def units_work(sc, algorithm: str) -> int:
    r"""What the three units' cores compute in ``sc``'s exchange steps under ``algorithm``, called directly
    in this process: no FMI layer, no master, nothing recorded. Returns the communication points visited.
    Per step it is what the FMUs compute; at the ends it evaluates the law once (Jacobi: twice) more than a
    co-simulation does, which the long-minus-short difference cancels.

    At :math:`t_n = t_0 + n h`, :math:`n = 0 \ldots N`: the trajectory's ``evaluate(t_n)``; the plant's tip
    position and velocity of its state :math:`x_n` (what the plant FMU computes for its outputs ``p`` and
    ``v``: ``core.tip()``); the controller core's
    ``output`` at :math:`(x_n, r_n)`; then, for :math:`n < N`, its ``advance(h)`` and the plant core's
    ``step(tau, h)``. Under ``jacobi`` the controller FMU's outputs are read at its previous inputs
    :math:`(x_{n-1}, r_{n-1})` (at :math:`n = 0`, its initial ones, :math:`(x_0, r_0)`): the output of the
    last ``doStep`` where ``advance`` left the controller's state as it was (exp2), else the law evaluated
    again (the integral moved: exp2-integral); ``doStep`` evaluates it at the new inputs
    :math:`(x_n, r_n)`, whose output its ``advance`` integrates; the plant receives the first, as in the
    co-simulation. The cores are built as :func:`arm_app.direct.simulate_direct` builds them.
    """
    from fmu_plant.plant import ArmPlantCore

    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps)
    ctrl, traj = sc.make_controller(), sc.trajectory
    jacobi = algorithm == "jacobi"
    t0, h, N = 0.0, sc.h, sc.n_steps
    previous = kept = None          # kept: the last doStep's output, while the controller's state stays
    for n in range(N + 1):
        x = plant.x
        refs = traj.evaluate(t0 + n * h)
        plant.tip()
        inputs = (x[:3], x[3:], *refs)
        sent = (kept if kept is not None else ctrl.output(*(previous or inputs)).tau) if jacobi else None
        tau = ctrl.output(*inputs).tau
        if n == N:
            break
        kept = None if ctrl.advance(h) else tau
        plant.step(tau if sent is None else sent, h)
        previous = inputs
    return N + 1


def _trivial(spec: dict) -> dict:
    """Cost of one FMI call into a pythonfmu FMU that does nothing (getReal, setReal, doStep), called as our
    master calls it (``raw``: the bare ctypes function, :func:`cosim.master.raw_calls`) and through FMPy's
    ``FMU2Slave`` methods (``fmpy``)."""
    import ctypes

    from fmpy.fmi2 import fmi2ValueReference

    from cosim.fmu import FmuUnit
    from cosim.master import raw_calls

    unit = FmuUnit(spec["fmu"], "trivial")
    n = spec["calls"]
    out = {}
    try:
        unit.initialize(0.0, None, {})
        fmu, raw = unit.fmu, raw_calls(unit)
        (u,), (y,) = unit.vr(["u"]), unit.vr(["y"])
        one, buf = ctypes.c_size_t(1), (ctypes.c_double * 1)(1.0)
        refs_u, refs_y = (fmi2ValueReference * 1)(u), (fmi2ValueReference * 1)(y)
        comp = raw.component
        calls = {("raw", "getReal"): lambda k: raw.get_real(comp, refs_y, one, buf),
                 ("raw", "setReal"): lambda k: raw.set_real(comp, refs_u, one, buf),
                 ("raw", "doStep"): lambda k: raw.do_step(comp, k * 1e-3, 1e-3, 1),
                 ("fmpy", "getReal"): lambda k: fmu.getReal([y]),
                 ("fmpy", "setReal"): lambda k: fmu.setReal([u], [1.0]),
                 ("fmpy", "doStep"): lambda k: fmu.doStep(currentCommunicationPoint=k * 1e-3,
                                                          communicationStepSize=1e-3)}
        for (how, name), call in calls.items():
            best = best_cpu = float("inf")
            for _ in range(spec["repeat"]):
                t0, c0 = time.perf_counter(), time.process_time()
                for k in range(n):
                    call(k)
                best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
                if name == "doStep":        # the FMU's time goes on: one fresh run per repeat
                    unit.reset()
                    unit.initialize(0.0, None, {})
            out[f"{how} {name}"], out[f"{how} {name} CPU"] = best / n, best_cpu / n
    finally:
        unit.close()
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
    ap.add_argument("--repeat", type=int, default=5, help="runs per measurement; the fastest is reported")
    ap.add_argument("--rounds", type=int, default=1,
                    help="rounds over every measurement, each in fresh processes; each keeps its fastest round")
    ap.add_argument("--scenario", default="exp2", choices=("exp1", "exp2", "exp2-integral"))
    ap.add_argument("--fmus", choices=("python", "c"), default="python",
                    help="the units' FMUs: pythonfmu (default) or C (build/fmus/c)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        spec = json.loads(args.child)
        print(json.dumps(_child(spec)), flush=True)
        if spec["kind"] == "trivial":
            # the trivial FMU is pythonfmu's own library, without the loader shim of ours: it may abort at
            # interpreter exit (its destructor frees Python's state twice, docs/export.md); skip the exit handlers
            os._exit(0)
        return

    from cosim.native_exchange import unavailable
    from arm_app.wiring import COLUMNS
    from arm_app.scenarios import build_scenario
    from cosim.ssp import write_ssp
    from arm_app.systems import export_ssp

    sc = build_scenario(args.scenario, "mass")
    c_fmus = args.fmus == "c"
    fmus = unit_fmus(args.fmus)
    rows = {}
    ours = [(f"ours, {alg}{'' if ex == 'native' else ', python loop'}", alg, ex)
            for alg in ("gauss-seidel", "jacobi") for ex in ("native", "python") if not (ex == "native" and
                                                                                        unavailable())]
    if c_fmus:          # ours pinned as well: the target compares the masters pinned
        ours += [(f"{label}, pinned", alg, ex) for label, alg, ex in ours]
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as d:
        lengths = (sc.n_steps, SHORT, MEMORY * sc.n_steps)
        ssp = {str(n): str(export_ssp(build_scenario(args.scenario, "mass", {"t_end": n * sc.h}),
                                      Path(d) / f"bench{n}.ssp", fmus)) for n in lengths}
        trivial_fmu = str(build_trivial(Path(d)))
        chain_ssp = {str(n): str(write_ssp(Path(d) / f"chain{n}.ssp", "chain", {u: trivial_fmu for u in "abc"}, {},
                                           0.0, n * sc.h, connections=CHAIN)) for n in lengths}
        base = dict(scenario=args.scenario, repeat=args.repeat, ssp=ssp, chain_ssp=chain_ssp, fmus=args.fmus)
        trivial = None
        # what ecos calls per step on the scenario and on the chain (counted once; in pythonfmu's slaves)
        calls = {} if c_fmus else {what: measure(dict(base, kind="ecos-calls", **chain))
                                   for what, chain in (("exp2", {}), ("chain", dict(chain=trivial_fmu)))}
        work = {}                   # algorithm: the units' work measured
        # every round measures every run once, in the same order: a slow phase of the machine (minutes
        # long on a shared one) then costs every run alike, and each run keeps its fastest round
        for _ in range(args.rounds):
            t = None if c_fmus else measure(dict(kind="trivial", fmu=trivial_fmu, calls=20000, repeat=args.repeat))
            if t is not None:
                trivial = t if trivial is None else {k: min(v, t[k]) for k, v in trivial.items()}
            for alg in () if c_fmus else ("gauss-seidel", "jacobi"):
                r = measure(dict(base, kind="work", algorithm=alg, repeat=5 * args.repeat))
                if r is not None and (alg not in work or r["step"] < work[alg]["step"]):
                    work[alg] = r
            for label, kind, pin, executor in (("direct simulation", "direct", False, None),
                                               *((label, alg, label.endswith("pinned"), ex)
                                                 for label, alg, ex in ours),
                                               ("ecos, jacobi", "ecos", False, None),
                                               ("ecos, jacobi, pinned", "ecos", True, None),
                                               ("libcosim, jacobi", "libcosim", False, None),
                                               ("libcosim, jacobi, pinned", "libcosim", True, None),
                                               ("trivial chain: ours, jacobi", "jacobi", False, "native"),
                                               ("trivial chain: ecos, jacobi, pinned", "ecos", True, None)):
                chain = dict(chain=trivial_fmu) if label.startswith("trivial chain") else {}
                if chain and (c_fmus or executor == "native" and unavailable()):
                    continue
                r = measure(dict(base, kind=kind, pin=pin, executor=executor, **chain))
                if r is not None and (label not in rows or r["step"] < rows[label]["step"]):
                    rows[label] = r
    n = sc.n_steps
    print(f"FMUs: {'C (build/fmus/c)' if c_fmus else 'pythonfmu (build/fmus)'}")
    print(f"{args.scenario}: {n} steps of {sc.h * 1e3:g} ms, {sc.t_end:g} s simulated; fastest of "
          f"{args.repeat} runs in each of {args.rounds} round(s), each master in a fresh process per round; "
          "CPU = all threads of that process")
    print(f"per step: ({n}-step run - {SHORT}-step run) / {n - SHORT}; set-up: the {SHORT}-step run")
    print(f"| run | us/step | CPU us/step | x real time | set-up [ms] | {n}-step run [s] | peak [MiB] | B/step |")
    print("|---|---|---|---|---|---|---|---|")
    for label, r in rows.items():
        print(f"| {label} | {r['step'] * 1e6:.1f} | {r['step_cpu'] * 1e6:.1f} | {sc.h / r['step']:.1f} | "
              f"{r['setup'] * 1e3:.0f} | {r['wall']:.3f} | {r['peak'] / 2**20:.2f} | {r['peak_step']:.0f} |")
    print(f"peak: of Python's traced memory during the {n}-step run; B/step: its growth per extra recorded step "
          f"from the {SHORT}-step run to a {MEMORY * n}-step run (target <= 200: one copy of the result, "
          f"{8 * len(COLUMNS)} B for the {len(COLUMNS)} columns; ecos and libcosim record nothing in Python)")

    def us(label, key="step"):
        return rows[label][key] * 1e6 if label in rows else None

    for key in ("step", "step_cpu"):
        if len(work) == 2:
            print(f"units' work per step{'' if key == 'step' else ' (CPU)'}, gauss-seidel / jacobi: "
                  f"{work['gauss-seidel'][key] * 1e6:.1f} / {work['jacobi'][key] * 1e6:.1f} us (the cores' "
                  "public methods called in one process, nothing recorded)")
    if trivial:
        floor = {k: v * 1e6 for k, v in trivial.items()}
        print("pythonfmu floor, trivial FMU [us/call]: " + ", ".join(
            f"{how} {name} {floor[f'{how} {name}']:.2f}" for how in ("raw", "fmpy")
            for name in ("getReal", "setReal", "doStep")))
        chain = us("trivial chain: ours, jacobi")
        if chain is not None:
            print(f"pythonfmu floor called from our compiled loop: the trivial chain's {chain:.1f} us/step / "
                  f"{CALLS} = {chain / CALLS:.2f} us/call (no ctypes call from Python around it)")
        for key, suffix in (("step", ""), ("step_cpu", " CPU")):
            clock = "wall" if key == "step" else "CPU"
            # the floor of one step's calls: 3 getReal, 2 setReal, 3 doStep of the trivial FMU, called bare
            fl = (3 * floor["raw getReal" + suffix] + 2 * floor["raw setReal" + suffix]
                  + 3 * floor["raw doStep" + suffix]) / CALLS
            for label, alg, _ in ours:
                c = us(label, key)
                if c is None:
                    continue
                if alg in work:
                    w = work[alg][key] * 1e6
                    print(f"overhead per FMI call ({clock}), {label[6:]}: ({c:.1f} - {w:.1f}) / {CALLS} = "
                          f"{(c - w) / CALLS:.2f} us, of which pythonfmu's floor {fl:.2f}: "
                          f"{(c - w) / CALLS - fl:.2f} us above it (target <= 2)")
                w = us("direct simulation", key)
                if w is not None:
                    print(f"overhead per FMI call ({clock}), {label[6:]}, against the direct simulation: "
                          f"({c:.1f} - {w:.1f}) / {CALLS} = {(c - w) / CALLS:.2f} us, of which pythonfmu's floor "
                          f"{fl:.2f}: {(c - w) / CALLS - fl:.2f} us above it (the units' work taken as the "
                          "direct simulation's)")
    d = us("direct simulation")
    for label, _, _ in ours:
        if label in rows and d is not None:
            print(f"co-simulation / direct, {label[6:]}: {us(label) / d:.2f}")
    for label, _, _ in ours:
        for other, target in (("ecos, jacobi, pinned", 0.5), ("libcosim, jacobi, pinned", 0.35),
                              ("ecos, jacobi", None), ("libcosim, jacobi", None)):
            o, j = us(other), us(label)
            if o is not None and j is not None and ("jacobi" in label or c_fmus):
                if c_fmus:
                    target = 0.5 if other.endswith("pinned") and label.endswith("pinned") else None
                t = f"  (target <= {target})" if target else ""
                cpu = f"; CPU {us(label, 'step_cpu') / us(other, 'step_cpu'):.2f}" if c_fmus else ""
                print(f"{label} / {other}: {j / o:.2f}{cpu}{t}")
    for what, counted in calls.items():
        if counted:
            print(f"ecos's FMI calls per step on {args.scenario if what == 'exp2' else 'the trivial chain'}: "
                  + ", ".join(f"{k} {v:g}" for k, v in counted.items()) + f"; {sum(counted.values()):g} in all "
                  f"(ours: {CALLS})")
    x, y = us("trivial chain: ours, jacobi"), us("trivial chain: ecos, jacobi, pinned")
    if x is not None and y is not None:
        print(f"trivial chain (3 trivial FMUs, the same {CALLS} calls per step), jacobi: ours {x:.1f}, ecos pinned "
              f"{y:.1f} us/step: ecos's own cost {y - x:.1f} us/step above ours")


if __name__ == "__main__":
    main()
