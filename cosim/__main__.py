"""The co-simulation of the task-space controlled arm, and FMPy-like tools for any FMU (``COMMAND --help``).

Each subcommand is one function registered with :func:`command` (its name, help
and a function adding its arguments); :func:`build_parser` builds the parser from
that table, so a new subcommand is one decorated function. Every user mistake
ends with exit code 2 and one message naming the unit, file or setting.

May import: every layer (the one module on top): ``cosim``, ``arm_app``, ``study``, the units, ``fmu_common``.
"""
from __future__ import annotations

import signal
import sys

if __name__ == "__main__":          # Ctrl-C while the libraries load: one line and exit 130, no traceback
    def _interrupted_while_loading(signum, frame):
        sys.stderr.write("interrupted (SIGINT) while loading\n")
        raise SystemExit(130)

    signal.signal(signal.SIGINT, _interrupted_while_loading)

import argparse
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable

from fmu_plant.arm import (InvalidInputError, InvalidParameterError, SingularPoseError,
                           UnreachablePoseError)

from .results import FORMATS
from arm_app.scenarios import ARM_SCENARIOS, RUN_SETTINGS, SCENARIOS, build_scenario, parse_assignment

MASTERS = ("fmpy", "direct")
USER_ERRORS = (InvalidParameterError, InvalidInputError, SingularPoseError, UnreachablePoseError)


class UsageError(ValueError):
    """A command-line argument that cannot be used (exit code 2, the message names it)."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option's default in its help text (``(default: X)``), except where there is none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or "default:" in text or action.default in (None, False, argparse.SUPPRESS) \
                or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def _user_errors():
    from .fmu import FmuLoadError
    from .master import ConfigurationError, SimulationError
    from .results import IncompleteResultError, ResultFileError, ResultSizeError
    from .ssp import SspError

    return USER_ERRORS + (UsageError, ConfigurationError, SimulationError, FmuLoadError, SspError, ResultSizeError,
                          ResultFileError, IncompleteResultError)


@dataclass(frozen=True)
class Command:
    """A subcommand: ``python -m cosim NAME ...``."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    epilog: str | None = None


COMMANDS: dict[str, Command] = {}


def command(name: str, help: str, arguments: Callable[[argparse.ArgumentParser], None] = lambda p: None,
            epilog: str | None = None):
    """Register the decorated ``f(args) -> exit code`` as the subcommand ``name``."""
    def register(run):
        COMMANDS[name] = Command(name, help, arguments, run, epilog)
        return run
    return register


def scenario_arguments(p: argparse.ArgumentParser, scenario: bool = True) -> None:
    """The scenario, ``--payload`` and ``--set`` arguments that several subcommands share."""
    if scenario:
        p.add_argument("scenario", choices=SCENARIOS, help="the experiment")
    p.add_argument("--payload", choices=("mass", "weight"), default="mass",
                   help="how the plant models the payload: its mass and inertia, or only its weight")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="an FMU variable by its name in the FMU, INSTANCE.NAME (plant.m_load=10, "
                        "controller.K_I[3]=-141, trajectory.square.speed=0.2; `info FMU` lists them), "
                        "a run setting without an instance (listed below), or INSTANCE.fmu=FILE (another "
                        "FMU of the same interface); repeatable")


SET_EPILOG = ("run settings (--set NAME=VALUE, no instance):\n"
              + "\n".join(f"  {k:<11} {v}" for k, v in RUN_SETTINGS.items())
              + "\nFMU variables (--set INSTANCE.NAME=VALUE): instances plant, controller, trajectory; names as "
                "in the FMUs,\n  e.g. plant.m_load, plant.q0[2], controller.nominal.m3, trajectory.square.speed, "
                "trajectory.lift.accel\n  (python -m cosim info build/fmus/ArmPlant.fmu lists a unit's variables)\n"
                f"arms described as data ({', '.join(ARM_SCENARIOS)}): the names of their FMUs, e.g. "
                "plant.mass[2], plant.q0[1],\n  controller.dx_max[1], trajectory.lift.accel (python -m cosim info "
                "build/fmus/Planar2Plant.fmu lists them);\n  elbow and controller= other than task-space are the "
                "paper arm's")


def _overrides(items, scenario: str) -> dict:
    """``--set`` items: FMU names and run settings, as :func:`build_scenario` takes (and checks) them."""
    return dict(parse_assignment(s) for s in items or [])


def _split_overrides(items, scenario: str):
    """``--set`` items: scenario parameters (FMU names, :func:`build_scenario` checks them), and
    ``INSTANCE.fmu=PATH`` unit swaps."""
    rest, swap = {}, {}
    for name, value in (parse_assignment(s) for s in items or []):
        inst, _, var = name.partition(".")
        if var == "fmu":
            swap[inst] = str(value)
        else:
            rest[name] = value
    return rest, swap


@contextmanager
def stop_on_signals(stop):
    """SIGINT and SIGTERM fill ``stop`` (a :class:`cosim.results.StopRequest`): the run (either master)
    stops between two steps, never inside an FMU call or a write, and its observers mark the result
    incomplete."""
    def handler(signum, frame):
        if stop.reason is None:
            stop.reason, stop.signum = f"interrupted by {signal.Signals(signum).name}", signum

    if threading.current_thread() is not threading.main_thread():     # only the main thread may set handlers
        yield
        return
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _run_arguments(p):
    p.add_argument("scenario", nargs="?", choices=SCENARIOS, help="the experiment (or --ssp FILE)")
    scenario_arguments(p, scenario=False)
    p.add_argument("--master", choices=MASTERS, default="fmpy",
                   help="fmpy: the FMUs, stepped by cosim.master; direct: the same equations in one program")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="the FMU master's order of exchange: zero-delay (gauss-seidel) or every output "
                        "first (jacobi, as libcosim and ecos)")
    p.add_argument("--ssp", metavar="FILE", help="run this SSP file instead of a scenario (its DefaultExperiment "
                                                 "gives the stop time, its step annotation the step)")
    p.add_argument("--stop-time", type=float, metavar="T", help="end time, s (default: the scenario's t_end)")
    p.add_argument("--step", type=float, metavar="H", help="communication step, s (default: the scenario's h, "
                                                           "1 ms)")
    p.add_argument("--columns", action="append", metavar="NAME[,NAME...]",
                   help="write only these columns (and time); default: all of them")
    p.add_argument("--event", action="append", metavar="TIME:INSTANCE.NAME=VALUE",
                   help="set an FMU variable at a time during the run (--master fmpy), e.g. "
                        "2.0:plant.m_load=0; repeatable")
    p.add_argument("--format", choices=FORMATS, default="csv", help="result file format")
    p.add_argument("--out", default="results", help="output folder")


def _columns(items) -> list[str] | None:
    if not items:
        return None
    cols = [c.strip() for item in items for c in item.split(",") if c.strip()]
    if not cols:
        raise UsageError("--columns: no column named")
    return cols


@command("run", "simulate one scenario (or SSP file) and write DIR/NAME.csv (or .parquet)", _run_arguments,
         epilog=SET_EPILOG)
def cmd_run(args) -> int:
    from .master import SimulationError
    from .results import Columns, ProgressBar, ResultWriter, RunInterrupted, StopRequest
    from .ssp import read_experiment

    if (args.scenario is None) == (args.ssp is None):
        raise UsageError("run needs a scenario or --ssp FILE (not both)")
    columns = _columns(args.columns)
    if args.ssp:
        t_start, t_stop, step = read_experiment(args.ssp)
        if t_start != 0.0:
            raise UsageError(f"--ssp {args.ssp}: DefaultExperiment startTime = {t_start!r}; only 0 is supported")
        name, base = Path(args.ssp).stem, "exp2"
    else:
        name, base = args.scenario, args.scenario
    if args.ssp:        # the SSP file's components: FMU names as they are, run settings h and t_end only
        overrides, swap = {}, {}
        for key, value in (parse_assignment(x) for x in args.set or []):
            inst, dot, var = key.partition(".")
            if var == "fmu":
                swap[inst] = str(value)
            elif not dot and key not in ("h", "t_end"):
                raise UsageError(f"--set {key}: with --ssp the run settings are h and t_end (--step, --stop-time); "
                                 f"FMU variables are COMPONENT.NAME")
            else:
                overrides[key] = value
    else:
        overrides, swap = _split_overrides(args.set, base)
    for flag, key, value in (("--stop-time", "t_end", args.stop_time), ("--step", "h", args.step)):
        if value is not None:
            if key in overrides:
                raise UsageError(f"{flag} and --set {key}=... both given: give one")
            overrides[key] = value
    if args.ssp:
        overrides.setdefault("t_end", t_stop)
        if step is not None:
            overrides.setdefault("h", step)
    events = parse_events(args.event)
    path = _result_path(args.out, name, args.format)
    stop, writer = StopRequest(), ResultWriter(path, args.format)
    sink = writer if columns is None else Columns(writer, columns)
    t0 = time.perf_counter()
    try:
        if args.master == "direct":
            from arm_app.direct import simulate_direct

            if args.ssp or swap:
                raise UsageError("--ssp and INSTANCE.fmu=... need --master fmpy")
            if events:
                raise UsageError("--event needs --master fmpy (the direct simulation applies only the "
                                 "scenario's own events)")
            if args.algorithm == "jacobi":
                raise UsageError("--algorithm jacobi needs --master fmpy (the direct simulation's one-sample "
                                 "delay is arm_app.direct.simulate_direct(delay=True))")
            sc = build_scenario(args.scenario, args.payload, overrides)
            with stop_on_signals(stop):            # streamed: memory independent of the number of steps
                simulate_direct(sc, observers=[sink, ProgressBar(name)], stop=stop)
        else:
            from arm_app.systems import scenario_events, scenario_system, simulate_fmus, simulate_ssp

            with stop_on_signals(stop):
                if args.ssp:
                    raw = {k: v for k, v in overrides.items() if k not in ("h", "t_end")}
                    sc = build_scenario(base, args.payload, {k: v for k, v in overrides.items() if k in
                                                             ("h", "t_end")})
                    simulate_ssp(args.ssp, sc, args.algorithm, raw, progress=True, swap=swap,
                                 observers=[sink], stop=stop, events=events)
                else:
                    sc = build_scenario(args.scenario, args.payload, overrides)
                    # the scenario's own timed events (exp2-pick-place), then those of --event
                    simulate_fmus(sc, args.algorithm, scenario_system(sc, swap=swap), progress=True,
                                  observers=[sink], stop=stop, events=scenario_events(sc) + events)
    except (RunInterrupted, SimulationError, FloatingPointError, *USER_ERRORS) as exc:
        if isinstance(exc, USER_ERRORS) and writer.written is None:      # before the run started: main says it
            raise
        kept = (f"; {writer.rows} rows computed up to t = {writer.last_time!r} s kept in {writer.written}"
                if writer.written and writer.rows else "; no result written")
        print(f"{'interrupted' if isinstance(exc, RunInterrupted) else 'error'}: {exc}{kept}", file=sys.stderr)
        return 128 + stop.signum if isinstance(exc, RunInterrupted) and stop.signum else 2
    except ValueError as exc:             # --columns naming a column the run does not record
        if "--columns" not in str(exc):
            raise
        raise UsageError(str(exc)) from None
    wall = time.perf_counter() - t0
    how = args.master if args.master == "direct" else f"{args.master}, {args.algorithm}"
    print(f"{name}: {sc.n_steps} steps of {sc.h:g} s ({how}) in {wall:.2f} s -> {path}")
    return 0


def _result_path(out: str, name: str, fmt: str) -> Path:
    """``OUT/NAME.FMT``, refused up front where it cannot be written (exit 2, naming why)."""
    if not out.strip():
        raise UsageError("--out '': name a folder (--out . for the current one)")
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {out}: is a file, not a folder")
    path = folder / f"{name}.{fmt}"
    from .results import incomplete_path

    for p in (path, incomplete_path(path)):
        if p.is_dir():
            raise UsageError(f"--out {out}: {p} is a folder; the result cannot be written there")
    return path


def parse_events(items) -> list:
    """``--event TIME:INSTANCE.NAME=VALUE`` items as :class:`cosim.master.Event` (UsageError naming a bad one)."""
    from .master import Event

    events = []
    for item in items or []:
        when, colon, assignment = item.partition(":")
        try:
            t = float(when)
        except ValueError:
            t = None
        if not colon or t is None or "=" not in assignment:
            raise UsageError(f"--event {item!r}: expected TIME:INSTANCE.NAME=VALUE, e.g. 2.0:plant.m_load=0")
        name, value = parse_assignment(assignment)
        inst, dot, var = name.partition(".")
        if not dot or not var:
            raise UsageError(f"--event {item!r}: name the variable as INSTANCE.NAME")
        events.append(Event(t, inst, var, value))
    return events


def _export_arguments(p):
    p.add_argument("scenario", choices=SCENARIOS, help="the experiment")
    p.add_argument("file", help="the .ssp file to write")
    scenario_arguments(p, scenario=False)
    p.add_argument("--event", action="append", metavar="TIME:INSTANCE.NAME=VALUE",
                   help="a timed event (see run --help): on an input, a signal source unit connected to it; on a "
                        "tunable parameter, the SSP file's annotation; repeatable")


@command("export-ssp", "write the scenario's closed loop as an SSP 1.0 file", _export_arguments, epilog=SET_EPILOG)
def cmd_export_ssp(args) -> int:
    from arm_app.systems import export_ssp

    overrides, swap = _split_overrides(args.set, args.scenario)   # INSTANCE.fmu=PATH: another FMU (e.g. FMI 3.0)
    sc = build_scenario(args.scenario, args.payload, overrides)
    path = export_ssp(sc, args.file, swap=swap, events=parse_events(args.event))
    print(f"wrote {path}")
    from .ssp import read_events

    n = len(read_events(path))
    if n:       # SSP 1.0 has no timed events, and no connection sets a parameter: the annotation holds them
        print(f"note: the file's {n} timed event(s) on tunable parameters are in its org.cosim.events annotation, "
              f"which only `python -m cosim run --ssp` applies; other SSP masters (OMSimulator, ecos, libcosim) run "
              f"the file without them (events on inputs are in the file as a signal source unit, which every "
              f"master runs)", file=sys.stderr)
    return 0


def _validate_arguments(p):
    p.add_argument("fmus", nargs="*", metavar="FMU", help="FMU files (default: the project's, built if needed)")


@command("validate", "run fmpy's validate_fmu on FMU files (exit 1 if one has problems)", _validate_arguments)
def cmd_validate(args) -> int:
    from arm_app.build import ensure_built, validate
    from .fmu import read_description

    if args.fmus:
        for f in args.fmus:
            read_description(f)          # a file that is no FMU: exit 2 naming it
        paths = [Path(f) for f in args.fmus]
    else:
        paths = list(ensure_built().values())
    bad = 0
    for path, problems in zip(paths, validate(paths).values()):
        print(f"{path if args.fmus else Path(path).stem}: {len(problems)} problem(s)")
        for p in problems:
            print(f"  {p}")
        bad += len(problems)
    return 1 if bad else 0


def _info_arguments(p):
    p.add_argument("fmu", metavar="FMU", help="an FMI 2.0 co-simulation FMU")


@command("info", "an FMU's model, experiment and variables (causality, type, unit, start)", _info_arguments)
def cmd_info(args) -> int:
    from .fmu import read_description

    md = read_description(args.fmu)
    de = md.defaultExperiment
    print(f"{args.fmu}: {md.modelName} (FMI {md.fmiVersion}, co-simulation {md.coSimulation.modelIdentifier}, "
          f"{md.generationTool or 'unknown tool'})")
    if md.description:
        print(f"  {md.description}")
    if de is not None:
        print(f"  default experiment: start {de.startTime or 0}, stop {de.stopTime or '-'}, "
              f"step {de.stepSize or '-'} s")
    rows = [(v.name, v.causality, v.variability or "", v.type, v.unit or "",
             "" if v.start is None else str(v.start), v.description or "") for v in md.modelVariables]
    head = ("name", "causality", "variability", "type", "unit", "start", "description")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(6)]
    print(f"{len(rows)} variables:")
    for r in [head, *rows]:
        print("  " + "  ".join(f"{c:<{w}}" for c, w in zip(r, widths)) + f"  {r[6]}".rstrip())
    return 0


def _simulate_arguments(p):
    p.add_argument("fmu", metavar="FMU", help="an FMI 2.0 co-simulation FMU, ours or any other")
    p.add_argument("--start", action="append", metavar="NAME=VALUE",
                   help="a start value of a parameter or input (its name in the FMU); repeatable")
    p.add_argument("--input", metavar="CSV", help="inputs over time: a header 'time,NAME,...' and rows; "
                                                  "interpolated linearly between rows")
    p.add_argument("--stop-time", type=float, metavar="T",
                   help="end time, s (default: the FMU's DefaultExperiment stopTime, else 1)")
    p.add_argument("--step", type=float, metavar="H",
                   help="communication step and output interval, s (default: the FMU's DefaultExperiment "
                        "stepSize, else stop time / 500)")
    p.add_argument("--output", metavar="CSV", help="result file (default: FMUNAME_out.csv in the current folder)")


def _typed(v, value, where: str):
    """``value`` (from :func:`parse_assignment`) as the type of the model variable ``v``."""
    t = v.type
    if t == "Real" and isinstance(value, float):
        return value
    if t in ("Integer", "Enumeration") and isinstance(value, float) and value == int(value):
        return int(value)
    if t == "Boolean" and isinstance(value, bool):
        return value
    if t == "String":
        return "" if value is None else str(value)
    raise UsageError(f"{where}: {value!r} is not a {t}")


@command("simulate", "simulate one FMU with start values and inputs, as fmpy simulate does", _simulate_arguments)
def cmd_simulate(args) -> int:
    import csv

    import numpy as np
    from fmpy import simulate_fmu

    from .fmu import read_description
    from .results import write_result

    md = read_description(args.fmu)
    variables = {v.name: v for v in md.modelVariables}
    starts = {}
    for item in args.start or []:
        name, value = parse_assignment(item.replace("--start", "", 1)) if "=" in item else (item, None)
        if value is None and "=" not in item:
            raise UsageError(f"--start expects NAME=VALUE, got {item!r}")
        v = variables.get(name)
        if v is None:
            raise UsageError(f"--start {name}: no variable {name!r} in {args.fmu} (python -m cosim info lists them)")
        if v.causality not in ("parameter", "input") or v.variability == "constant":
            raise UsageError(f"--start {name}: a {v.variability} {v.causality} cannot be set")
        starts[name] = _typed(v, value, f"--start {name}")
    de = md.defaultExperiment
    stop = args.stop_time if args.stop_time is not None else float(de.stopTime) if de and de.stopTime else 1.0
    start_time = float(de.startTime) if de and de.startTime else 0.0
    if not (stop > start_time and np.isfinite(stop)):
        raise UsageError(f"--stop-time {stop!r}: must be finite and after the start time {start_time!r}")
    step = args.step if args.step is not None else float(de.stepSize) if de and de.stepSize \
        else (stop - start_time) / 500
    if not (step > 0 and np.isfinite(step)) or (stop - start_time) / step > 10**8:
        raise UsageError(f"--step {step!r}: must be > 0, finite, and give at most 1e8 steps")
    inputs = None
    if args.input:
        try:
            with open(args.input, newline="", encoding="utf-8") as f:
                rows = list(csv.reader(f))
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"--input {args.input}: cannot read it ({exc})") from None
        if len(rows) < 2 or not rows[0] or rows[0][0].strip() != "time":
            raise UsageError(f"--input {args.input}: needs a header 'time,NAME,...' and at least one row")
        names = [n.strip() for n in rows[0]]
        for n in names[1:]:
            if n not in variables or variables[n].causality != "input":
                raise UsageError(f"--input {args.input}: column {n!r} is not an input of {args.fmu}")
        try:
            data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
        except ValueError as exc:
            raise UsageError(f"--input {args.input}: {exc}") from None
        if data.shape[1] != len(names) or np.any(np.diff(data[:, 0]) < 0) or not np.isfinite(data).all():
            raise UsageError(f"--input {args.input}: every row needs {len(names)} finite numbers, time not "
                             f"decreasing")
        inputs = np.array([tuple(r) for r in data], dtype=[(n, np.float64) for n in names])
    out = Path(args.output) if args.output else Path(f"{md.coSimulation.modelIdentifier}_out.csv")
    if out.is_dir():
        raise UsageError(f"--output {out}: is a folder")
    try:
        result = simulate_fmu(str(args.fmu), fmi_type="CoSimulation", start_time=start_time, stop_time=stop,
                              step_size=step, output_interval=step, start_values=starts, input=inputs)
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions for failing FMUs
        print(f"error: {args.fmu}: the simulation failed: {exc}", file=sys.stderr)
        return 2
    names = list(result.dtype.names)
    flat = np.empty((len(result), len(names)))
    for j, n in enumerate(names):
        flat[:, j] = result[n].astype(float)
    write_result(out, flat.view(np.dtype([(n, np.float64) for n in names])).reshape(len(result)))
    print(f"{md.modelName}: {len(result)} rows, {len(names) - 1} outputs, to t = {stop:g} s in steps of {step:g} s "
          f"-> {out}")
    return 0


def _plot_arguments(p):
    p.add_argument("result", metavar="RESULT", help="a result file (CSV or Parquet) of run or simulate")
    p.add_argument("columns", nargs="*", metavar="COLUMN", help="columns to plot (default: every column)")
    p.add_argument("--out", metavar="PNG", help="the figure file (default: RESULT with the suffix .png)")


@command("plot", "plot columns of a result file against time (matplotlib)", _plot_arguments)
def cmd_plot(args) -> int:
    from .results import plot_result, read_result

    path = Path(args.result)
    if not path.is_file():
        raise UsageError(f"{args.result}: {'is a folder' if path.is_dir() else 'no such file'}")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError("plot needs matplotlib: pip install matplotlib") from None
    out = Path(args.out) if args.out else path.with_suffix(".png")
    try:
        plot_result(read_result(path), args.columns, out)
    except KeyError as exc:
        raise UsageError(f"{args.result}: {exc.args[0]}") from None
    except ValueError as exc:
        if "Format" in str(exc) or "format" in str(exc):
            raise UsageError(f"--out {out}: {exc}") from None
        raise
    print(f"wrote {out}")
    return 0


def _demo_arguments(p):
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a parameter of every experiment, as run --set takes it (plant.m_load=10, h=0.0005)")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--update-docs", metavar="DIR",
                   help="also rewrite the generated tables in DIR/reproduction.md, interface.md and cosim.md")


@command("demo", "reproduce Section 4: CSV, figures and a summary", _demo_arguments)
def cmd_demo(args) -> int:
    from study.experiments import run_all, summarize, write_summary
    from study.figures import write_figures

    from arm_app.build import ensure_built, validate

    out = Path(args.out)
    t0 = time.perf_counter()
    fmus = ensure_built()
    problems = {n: p for n, p in validate(fmus.values()).items() if p}
    print(f"FMUs in {Path(next(iter(fmus.values()))).parent}: {', '.join(fmus)}; "
          f"fmpy validation: {problems or 'no problems'}")
    from arm_app.direct import simulate_direct
    from arm_app.systems import simulate_fmus
    from arm_app.wiring import vector_columns

    # the paper's experiments through the FMU co-simulation (Gauss-Seidel), each checked
    # against the direct simulation
    worst = [0.0]

    def cosimulate(sc):
        r = simulate_fmus(sc, "gauss-seidel")
        d = simulate_direct(sc)
        worst[0] = max(worst[0], *(float(abs(r[c] - d[c]).max()) for c in vector_columns(d, "plant.p")))
        return r

    scenarios, results = run_all(out, dict(parse_assignment(x) for x in args.set or []), simulate=cosimulate)
    print(f"co-simulation (FMPy master, gauss-seidel) against direct simulation: largest tip difference "
          f"{worst[0]:.3g} m over {sum(len(v) if isinstance(v, dict) else 1 for v in results.values())} runs")
    summary = summarize(scenarios, results)
    md = write_summary(summary, out)
    md.write_text(md.read_text() + f"\nAll runs went through the FMUs (FMPy master, Gauss-Seidel, h = 1 ms); "
                  f"largest tip difference from the direct simulation: {worst[0]:.3g} m.\n")
    figs = write_figures(results, scenarios, out)
    print(md.read_text())
    if args.update_docs:
        from study.docgen import convergence_markdown, interface_markdown, replace_block
        from study.experiments import render_summary

        docs = Path(args.update_docs)
        for name, body in (("reproduction.md", render_summary(summary)), ("interface.md", interface_markdown()),
                           ("cosim.md", convergence_markdown())):
            changed = replace_block(docs / name, body)
            print(f"{docs / name}: {'updated' if changed else 'already current'}")
    pngs = sum(Path(f).suffix == ".png" for f in figs)
    print(f"wrote {pngs} figures, CSV files and {md} to {out}/ in {time.perf_counter() - t0:.1f} s")
    return 0


@command("poles", "closed-loop poles at the scenario's end pose", scenario_arguments, epilog=SET_EPILOG)
def cmd_poles(args) -> int:
    from study.analysis import linearised_poles, pole_table

    sc = build_scenario(args.scenario, args.payload, _overrides(args.set, args.scenario))
    rep = linearised_poles(sc)
    print(f"{args.scenario}, payload {args.payload}: equilibrium q = {rep.q_eq.round(6).tolist()} rad, "
          f"Gamma_zz = {rep.gamma[-1, -1]:.6f} (task acceleration per commanded acceleration, 1)")
    print("  poles: real [1/s]  imaginary [rad/s]  damping ratio [1]")
    for re, im, z in pole_table(rep):
        print(f"  {re:+.5f} {im:+.5f}j 1/s   zeta = {z:.5f}")
    return 0


def _compare_arguments(p):
    p.add_argument("--out", default="results/compare", help="output folder")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the sweep (default: cores)")
    p.add_argument("--update-docs", metavar="DIR", help="also rewrite the generated tables in DIR/comparison.md")


@command("compare", "task-space control against joint-space PID and computed torque", _compare_arguments)
def cmd_compare(args) -> int:
    from study.compare import comparison_markdown, run_comparison, sweep, write_figures

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = run_comparison(out)
    cases = sweep(workers=args.workers)
    md = comparison_markdown(results, cases)
    (out / "comparison.md").write_text("# Task-space control against joint-space baselines\n\n" + md + "\n")
    figs = write_figures(results, cases, out)
    print(md)
    pngs = sum(Path(f).suffix == ".png" for f in figs)
    print(f"wrote {pngs} figures, {len(figs) - pngs} Parquet files, CSV files and {out / 'comparison.md'} in "
          f"{time.perf_counter() - t0:.1f} s ({len(cases)} sweep cases)")
    if args.update_docs:
        from study.docgen import replace_block

        doc = Path(args.update_docs) / "comparison.md"
        print(f"{doc}: {'updated' if replace_block(doc, md) else 'already current'}")
    return 0


@command("native-env", "print the LD_PRELOAD and PYTHONPATH a non-Python FMU host needs")
def cmd_native_env(args) -> int:
    from arm_app.build import fmu_site_dirs

    from .native import environment_script

    sys.stdout.write(environment_script(fmu_site_dirs()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of every registered subcommand (:data:`COMMANDS`)."""
    ap = argparse.ArgumentParser(prog="python -m cosim", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for c in COMMANDS.values():
        p = sub.add_parser(c.name, help=c.help, description=c.help, epilog=c.epilog, formatter_class=HelpFormatter)
        c.arguments(p)
        p.set_defaults(func=c.run)
    from arm_app.sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub, formatter_class=HelpFormatter)
    return ap


def main(argv=None) -> int:
    """Run the command line ``argv``; the exit code: 0, 1 (a check found problems), 2 (a mistake, named),
    128 + the signal of an interrupted run."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:                              # the parser imports the sweep's libraries: Ctrl-C there is one line too
        parser = build_parser()
    except KeyboardInterrupt:
        print("interrupted (SIGINT) while loading", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except _user_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:            # a file or folder the command cannot read or write, named
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (SIGINT)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
