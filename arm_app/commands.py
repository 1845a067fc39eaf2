"""The arm's commands of ``python -m cosim``: ``run``, ``export-ssp``, ``sweep`` and ``native-env``, registered
with :mod:`cosim.cli` (entry points ``cosim.commands`` in ``pyproject.toml``), and the arm's user mistakes.

May import: ``arm_app``, ``cosim``, the unit packages, ``fmu_common``; never ``study``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fmu_plant.arm import (InvalidInputError, InvalidParameterError, SingularPoseError,
                           UnreachablePoseError)

from cosim.cli import UsageError, command, command_with_parser, parse_assignment, stop_on_signals, user_errors
from cosim.results import FORMATS
from arm_app.scenarios import ARM_SCENARIOS, RUN_SETTINGS, SCENARIOS, build_scenario
from arm_app.sweep import add_parser as add_sweep_parser

MASTERS = ("fmpy", "direct")
USER_ERRORS = (InvalidParameterError, InvalidInputError, SingularPoseError, UnreachablePoseError)
user_errors(*USER_ERRORS)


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


def set_overrides(items) -> dict:
    """``--set`` items: FMU names and run settings, as :func:`build_scenario` takes (and checks) them."""
    return dict(parse_assignment(s) for s in items or [])


def _split_overrides(items):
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
    from cosim.master import SimulationError
    from cosim.results import Columns, ProgressBar, ResultWriter, RunInterrupted, StopRequest
    from cosim.ssp import read_experiment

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
        overrides, swap = _split_overrides(args.set)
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
    from cosim.results import incomplete_path

    for p in (path, incomplete_path(path)):
        if p.is_dir():
            raise UsageError(f"--out {out}: {p} is a folder; the result cannot be written there")
    return path


def parse_events(items) -> list:
    """``--event TIME:INSTANCE.NAME=VALUE`` items as :class:`cosim.master.Event` (UsageError naming a bad one)."""
    from cosim.master import Event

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

    overrides, swap = _split_overrides(args.set)   # INSTANCE.fmu=PATH: another FMU (e.g. FMI 3.0)
    sc = build_scenario(args.scenario, args.payload, overrides)
    path = export_ssp(sc, args.file, swap=swap, events=parse_events(args.event))
    print(f"wrote {path}")
    from cosim.ssp import read_events

    n = len(read_events(path))
    if n:       # SSP 1.0 has no timed events, and no connection sets a parameter: the annotation holds them
        print(f"note: the file's {n} timed event(s) on tunable parameters are in its org.cosim.events annotation, "
              f"which only `python -m cosim run --ssp` applies; other SSP masters (OMSimulator, ecos, libcosim) run "
              f"the file without them (events on inputs are in the file as a signal source unit, which every "
              f"master runs)", file=sys.stderr)
    return 0


@command("native-env", "print the LD_PRELOAD and PYTHONPATH a non-Python FMU host needs")
def cmd_native_env(args) -> int:
    from arm_app.build import fmu_site_dirs

    from cosim.native import environment_script

    sys.stdout.write(environment_script(fmu_site_dirs()))
    return 0


command_with_parser("sweep")(add_sweep_parser)
