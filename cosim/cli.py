"""The command line ``python -m cosim``: its table of subcommands, parser, exit codes and signal handling, and the
commands for any FMU (``info``, ``validate``, ``simulate``, ``plot``).

The layers above add their own commands through the entry points ``cosim.commands`` (docs/architecture.md); a
command's module is imported only when that command runs (or ``--help`` lists every one).

May import: ``cosim``; nothing of the units, ``arm_app`` or ``study``.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

DESCRIPTION = ("Co-simulation of FMI units: FMPy-like tools for any FMU, and the commands of the installed layers "
               "(``COMMAND --help``).")
COMMAND_GROUP = "cosim.commands"   # entry point: NAME = "module that registers the command NAME"
FMU_GROUP = "cosim.fmus"           # entry point: NAME = "module:function() -> {name: FMU path}" (validate's default)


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

    return tuple(LAYER_ERRORS) + (UsageError, ConfigurationError, SimulationError, FmuLoadError, SspError,
                                  ResultSizeError, ResultFileError, IncompleteResultError)


@dataclass(frozen=True)
class Command:
    """A subcommand: ``python -m cosim NAME ...``."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    epilog: str | None = None

    def add(self, subparsers, **kwargs) -> None:
        p = subparsers.add_parser(self.name, help=self.help, description=self.help, epilog=self.epilog, **kwargs)
        self.arguments(p)
        p.set_defaults(func=self.run)


@dataclass(frozen=True)
class OwnParserCommand:
    """A subcommand that adds its own parser: ``add(subparsers, **kwargs)`` calls ``subparsers.add_parser(name,
    **kwargs)`` and sets the parser's ``func``."""

    name: str
    add: Callable[..., None]


COMMANDS: dict[str, Command | OwnParserCommand] = {}
LAYER_ERRORS: list[type[Exception]] = []    # the layers' user mistakes (user_errors): exit code 2 as cosim's own
UNAVAILABLE: dict[str, str] = {}            # a command whose module cannot be loaded -> why


def _register(name: str, entry, function) -> None:
    """Enter ``entry`` as the subcommand ``name``; a name another module registered already is refused (a layer
    cannot replace cosim's or another layer's command), the same module may register it again (a reload)."""
    old = COMMANDS.get(name)
    if old is not None:
        owner = getattr(old, "run", None) or old.add
        if (owner.__module__, owner.__qualname__) != (function.__module__, function.__qualname__):
            raise ValueError(f"the command {name!r} of {function.__module__} is registered already, by "
                             f"{owner.__module__}")
    COMMANDS[name] = entry


def command(name: str, help: str, arguments: Callable[[argparse.ArgumentParser], None] = lambda p: None,
            epilog: str | None = None):
    """Register the decorated ``f(args) -> exit code`` as the subcommand ``name``."""
    def register(run):
        _register(name, Command(name, help, arguments, run, epilog), run)
        return run
    return register


def command_with_parser(name: str):
    """Register the decorated ``add(subparsers, **kwargs)`` as the subcommand ``name`` (:class:`OwnParserCommand`)."""
    def register(add):
        _register(name, OwnParserCommand(name, add), add)
        return add
    return register


def user_errors(*classes: type[Exception]) -> None:
    """Declare the exception classes of a layer that are a user's mistake: exit code 2 and ``error: MESSAGE``."""
    LAYER_ERRORS.extend(c for c in classes if c not in LAYER_ERRORS)


def _installed(group: str) -> list:
    return list(entry_points(group=group))


def load_commands(names=None) -> None:
    """Import the modules that register the commands ``names`` (default: every installed one, entry points
    :data:`COMMAND_GROUP`). A module that fails to import, or registers no command of its entry point's name,
    leaves that command in :data:`UNAVAILABLE` with the reason; the other commands are unaffected."""
    failed: dict[str, str] = {}
    for ep in _installed(COMMAND_GROUP):
        if ep.name in COMMANDS or ep.name in UNAVAILABLE or (names is not None and ep.name not in names):
            continue
        if ep.value not in failed:
            before = set(COMMANDS)
            try:
                ep.load()
            except Exception as exc:  # noqa: BLE001 - a layer's module may fail to import in any way
                failed[ep.value] = f"{ep.value} failed to import ({type(exc).__name__}: {exc})"
                for half in set(COMMANDS) - before:    # registered before the module failed: not runnable
                    del COMMANDS[half]
        if ep.name not in COMMANDS:
            UNAVAILABLE[ep.name] = failed.get(ep.value, f"{ep.value} registers no command {ep.name!r}")


def layer_fmus() -> list[Path]:
    """The FMUs the installed layers provide (entry points :data:`FMU_GROUP`), built by them if needed."""
    providers = _installed(FMU_GROUP)
    if not providers:
        raise UsageError("validate: name the FMU files (no installed layer provides FMUs)")
    paths = []
    for ep in providers:
        try:
            provide = ep.load()
        except Exception as exc:  # noqa: BLE001 - a layer's module may fail to import in any way
            raise UsageError(f"validate: the FMUs of {ep.name} are unavailable: {ep.value} failed to import "
                             f"({type(exc).__name__}: {exc})") from None
        paths += [Path(p) for p in provide().values()]
    return paths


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


def parse_value(text: str):
    """``'1.5' -> 1.5``, ``'true' -> True``, ``'inf' -> inf``, anything else stays a string."""
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "rule"):
        return None
    try:
        return float(t)
    except ValueError:
        return t


def parse_assignment(text: str, option: str = "--set") -> tuple[str, object]:
    """Split ``NAME=VALUE`` of the command-line option ``option`` (a :class:`UsageError` naming the text if
    there is no ``=``)."""
    if "=" not in text:
        raise UsageError(f"{option} expects NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    return name.strip(), parse_value(value)


def _validate_arguments(p):
    p.add_argument("fmus", nargs="*", metavar="FMU", help="FMU files (default: the project's, built if needed)")


@command("validate", "run fmpy's validate_fmu on FMU files (exit 1 if one has problems)", _validate_arguments)
def cmd_validate(args) -> int:
    from fmpy.validation import validate_fmu

    from .fmu import read_description

    if args.fmus:
        for f in args.fmus:
            read_description(f)          # a file that is no FMU: exit 2 naming it
        paths = [Path(f) for f in args.fmus]
    else:
        paths = layer_fmus()
    bad = 0
    for path, problems in zip(paths, [validate_fmu(str(p)) for p in paths]):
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
        name, value = parse_assignment(item.replace("--start", "", 1) if "=" in item else item, "--start")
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


def _owner(c) -> str:
    """The module that registered the command ``c``."""
    return (getattr(c, "run", None) or c.add).__module__


def _named_command(argv) -> str | None:
    return str(argv[0]) if argv and not str(argv[0]).startswith("-") else None


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser of the registered subcommands (:data:`COMMANDS`): cosim's, with the installed layers' commands
    loaded (:func:`load_commands`): the one ``argv`` names, else every one. A command that cannot be loaded is
    listed with the reason."""
    name = _named_command(argv)
    if name not in COMMANDS:
        load_commands([name] if name in {ep.name for ep in _installed(COMMAND_GROUP)} else None)
    ap = argparse.ArgumentParser(prog="python -m cosim", description=DESCRIPTION)
    sub = ap.add_subparsers(dest="command", required=True)
    for c in list(COMMANDS.values()):
        if _owner(c) != __name__:                      # a layer's command: its arguments may fail to build
            try:
                c.add(argparse.ArgumentParser().add_subparsers(), formatter_class=HelpFormatter)
            except Exception as exc:  # noqa: BLE001 - a layer's code may fail in any way
                del COMMANDS[c.name]
                UNAVAILABLE[c.name] = (f"{_owner(c)} could not build its arguments "
                                       f"({type(exc).__name__}: {exc})")
                continue
        c.add(sub, formatter_class=HelpFormatter)
    for name, why in UNAVAILABLE.items():
        if name not in COMMANDS:
            sub.add_parser(name, help=f"unavailable: {why}")
    return ap


def main(argv=None) -> int:
    """Run the command line ``argv``; the exit code: 0, 1 (a check found problems), 2 (a mistake, named),
    128 + the signal of an interrupted run."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    argv = sys.argv[1:] if argv is None else argv
    try:                              # the parser imports the commands' libraries: Ctrl-C there is one line too
        parser = build_parser(argv)
    except KeyboardInterrupt:
        print("interrupted (SIGINT) while loading", file=sys.stderr)
        return 130
    name = _named_command(argv)
    if name in UNAVAILABLE and name not in COMMANDS:
        print(f"error: python -m cosim {name} is unavailable: {UNAVAILABLE[name]}", file=sys.stderr)
        return 2
    if name is not None and name not in COMMANDS and not _installed(COMMAND_GROUP):
        print(f"note: no commands of the layers above cosim are installed (entry points {COMMAND_GROUP}); "
              f"`pip install -e .` in the project installs its own", file=sys.stderr)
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

