"""Repeated runs of FMUs and of the exp2 closed loop (SSP) in third-party FMI hosts, with no environment.

    python bench/third_party_hosts.py [FMU or DIR ...] [--runs 20] [--env clean normal]
        [--hosts fmucheck fmusim ecos libcosim cosim] [--fmucheck PATH] [--fmusim PATH]
        [--stop T] [--step H] [--timeout S] [--root TREE] [--ssp-c] [--ssp-set NAME=VALUE ...]

FMUs: the arguments (``.fmu`` files, or folders of them; give them before the options, or after ``--``); default
``build/fmus`` and ``build/fmus/c`` of ``--root`` (default: this tree). The closed loop is the SSP written by
``python -m cosim export-ssp exp2`` in ``--root`` (its own FMUs; ``--ssp-c``: every unit's C FMU, as
``--set plant.fmu=build/fmus/c/ArmPlant.fmu`` ... does; ``--ssp-set`` passes any ``--set`` on).

Hosts: ``fmucheck`` (the FMU Compliance Checker simulating each FMI 2.0 co-simulation FMU standalone, ``-h``
step, ``-s`` stop, ``-l 3``), ``fmusim`` (Reference-FMUs' simulator, each FMI 2.0 or 3.0 FMU standalone as
co-simulation), ``ecos`` (the ecos command line of the ecospy wheel on the SSP), ``libcosim`` (libcosimpy
stepping the SSP, in a process of its own), ``cosim`` (``python -m cosim run exp2 --master fmpy --ssp``).
fmuCheck and fmusim are found from ``--fmucheck``/``--fmusim``, else the ``FMUCHECK``/``FMUSIM`` environment
variables, else ``/work/hosts/bin/fmuCheck.linux64`` and ``/work/hosts/bin/fmusim``. A host that is not found is
listed as absent.

Environments: ``clean`` runs every host as ``env -i PATH=/usr/bin:/bin TMPDIR=<the run's folder>`` (TMPDIR so
that hosts that unpack archives do so in the run's folder, which is removed); ``normal`` with this process's
environment (TMPDIR likewise). The standalone hosts use the FMU's default experiment unless
``--stop``/``--step`` are given; the SSP hosts run the scenario's ``t_end`` with its step ``h``.

Each run is one process (group) with a timeout. Outcomes: *clean* (exit 0, no error line in its output, and its
result reaches the stop time), *errors* (non-zero exit, or exit 0 with error lines), *aborts* (ended by a
signal; a run past its timeout is killed and counted as an abort by SIGKILL), *short* (exit 0, no error line,
but the result CSV ends before the stop time, one step short allowed; libcosim writes none). Prints a table and
the first problem of each cell; asserts nothing.
"""
from __future__ import annotations

import argparse
import csv
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOSTS_BIN = Path("/work/hosts/bin")
CLEAN_PATH = "/usr/bin:/bin"
SCENARIO = "exp2"
C_UNITS = {"plant": "ArmPlant", "trajectory": "TaskTrajectory", "controller": "TaskSpaceController"}  # exp2's units
HOST_NAMES = ("fmucheck", "fmusim", "ecos", "libcosim", "cosim")

# lines that report an error, per host (each host's own log format)
ERROR_LINES = {
    "fmucheck": re.compile(r"\[(ERROR|FATAL)\]|FMU status:(Error|Fatal)|^\s*[1-9]\d* Error\(s\)", re.M),
    "fmusim": re.compile(r"^\[(Error|Fatal)\]", re.M),
    "ecos": re.compile(r"\[(error|critical)\]", re.M | re.I),
    "libcosim": re.compile(r"\[(error|fatal)\]|^Traceback|Error: ", re.M | re.I),
    "cosim": re.compile(r"^Traceback|^\S*Error\b|^error: ", re.M),
}

# libcosim steps the SSP in a process of its own: argv = ssp, step size (s), number of steps
LIBCOSIM_SCRIPT = """\
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.WARNING)
ssp, h, n = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
ex = CosimExecution.from_ssp_file(ssp, step_size=int(round(h * 1e9)))
for i in range(n):
    if not ex.step():
        print(f"Error: step {i + 1} of {n} failed", file=sys.stderr)
        sys.exit(1)
print(f"stepped {n} steps of {h} s")
"""


@dataclass
class Fmu:
    """What a standalone host needs to know of an FMU file."""

    path: Path
    name: str
    fmi_version: str        # "2.0", "3.0", ...
    cosimulation: bool
    stop: float | None
    step: float | None

    @classmethod
    def read(cls, path: Path) -> Fmu:
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        de = root.find("DefaultExperiment")

        def number(key):
            value = None if de is None else de.get(key)
            return None if value is None else float(value)

        return cls(path, root.get("modelName") or path.stem, root.get("fmiVersion", "?"),
                   root.find("CoSimulation") is not None, number("stopTime"), number("stepSize"))

    @property
    def label(self) -> str:
        return f"{self.path.parent.name}/{self.path.stem} (FMI {self.fmi_version})"


@dataclass
class Cell:
    """Outcomes of the repeated runs of one host on one FMU or system in one environment."""

    runs: int = 0
    clean: int = 0
    errors: int = 0
    aborts: int = 0
    short: int = 0          # exit 0, no error line, but its output stops before the stop time
    seconds: float = 0.0
    first_problem: str = ""
    note: str = ""          # why the cell was not run (absent host, FMI version it does not read)

    def add(self, returncode: int, output: str, error_re: re.Pattern, seconds: float,
            reached: float | None = None) -> None:
        self.runs += 1
        self.seconds += seconds
        bad = [m.group(0) for m in error_re.finditer(output)]
        if returncode < 0:
            self.aborts += 1
            sig = -returncode
            problem = f"signal {sig} ({signal.Signals(sig).name})" if sig in signal.valid_signals() else \
                f"signal {sig}"
        elif returncode != 0 or bad:
            self.errors += 1
            problem = f"exit {returncode}"
        elif reached is not None:
            self.short += 1
            problem = f"exit 0, output ends at t = {reached:g}"
        else:
            self.clean += 1
            return
        if not self.first_problem:
            self.first_problem = f"{problem}: {summary(output, error_re)}"

    def text(self) -> str:
        if self.note:
            return self.note
        return f"{self.runs}/{self.clean}/{self.errors}/{self.aborts}/{self.short}"


def summary(output: str, error_re: re.Pattern, width: int = 200) -> str:
    """The first error line of ``output`` and the line after it (else its last line), on one line."""
    lines = [ln.strip() for ln in output.strip().splitlines() if ln.strip()]
    for i, ln in enumerate(lines):
        if error_re.search(ln):
            return " | ".join(lines[i:i + 2])[:width]
    return (lines[-1] if lines else "<no output>")[:width]


@dataclass
class Runner:
    """Runs one host command repeatedly, each time in a fresh folder, in a given environment."""

    env_name: str
    runs: int
    timeout: float
    error_res: dict = field(default_factory=lambda: ERROR_LINES)

    def environment(self, tmp: str) -> tuple[list[str], dict | None]:
        if self.env_name == "clean":
            return ["env", "-i", f"PATH={CLEAN_PATH}", f"TMPDIR={tmp}"], None
        return [], {**os.environ, "TMPDIR": tmp}

    def run(self, host: str, make_cmd: Callable[[Path], list[str]], cwd: Path | None = None,
            result: Callable[[Path], Path] | None = None, t_stop: float = 0.0, step: float = 0.0) -> Cell:
        """``runs`` runs of ``make_cmd(run folder)``; ``result(run folder)``, a CSV, must reach ``t_stop``.

        A CSV may end one step short of ``t_stop`` (ecos does) and still count as complete.
        """
        cell = Cell()
        for _ in range(self.runs):
            with tempfile.TemporaryDirectory(prefix=f"3p_{host}_") as d:
                prefix, env = self.environment(d)
                cmd = prefix + make_cmd(Path(d))
                t0 = time.perf_counter()
                rc, out = run_process(cmd, cwd or Path(d), env, self.timeout)
                seconds = time.perf_counter() - t0
                reached = None
                if result is not None and rc == 0:
                    t = last_time(result(Path(d)))
                    reached = t if t < t_stop - 1.01 * step else None
                cell.add(rc, out, self.error_res[host], seconds, reached)
        return cell


def run_process(cmd: list[str], cwd: Path, env: dict | None, timeout: float) -> tuple[int, str]:
    """Exit code (negative: the signal) and output of ``cmd``; past ``timeout`` its process group is killed."""
    with subprocess.Popen(cmd, cwd=str(cwd), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, errors="replace", start_new_session=True) as proc:
        try:
            out, _ = proc.communicate(timeout=timeout)
            return proc.returncode, out
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
            return -signal.SIGKILL, as_text(out) + f"\ntimeout after {timeout:g} s: process group killed"


def last_time(path: Path) -> float:
    """The time in the last row of a CSV file (its ``time`` column, else the first); -inf if none."""
    try:
        rows = [r for r in csv.reader(path.read_text(errors="replace").splitlines()) if r]
    except OSError:
        return float("-inf")
    if len(rows) < 2:
        return float("-inf")
    names = [c.strip().strip('"') for c in rows[0]]
    col = names.index("time") if "time" in names else 0
    try:
        return float(rows[-1][col])
    except (IndexError, ValueError):
        return float("-inf")


def as_text(data) -> str:
    if data is None:
        return ""
    return data.decode(errors="replace") if isinstance(data, bytes) else data


def find_program(option: Path | None, variable: str, default: Path) -> tuple[Path | None, str]:
    """``option``, else ``$variable``, else ``default``: the program, or None and what was tried."""
    if option is not None:
        path, source = option, "option"
    elif os.environ.get(variable):
        path, source = Path(os.environ[variable]), f"${variable}"
    else:
        path, source = default, "default"
    if path.is_file() and os.access(path, os.X_OK):
        return path, ""
    return None, f"absent (no executable file at {path}, from {source})"


def ecos_program() -> tuple[Path | None, str]:
    sys.path.insert(0, str(ROOT))
    try:
        from cosim.native import NativeHostUnavailable, ecos_executable
    except ImportError as exc:
        return None, f"absent ({exc})"
    try:
        return ecos_executable(), ""
    except NativeHostUnavailable as exc:
        return None, f"absent ({exc})"


def has_module(name: str) -> bool:
    res = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, check=False)
    return res.returncode == 0


def collect_fmus(paths: list[Path], root: Path) -> list[Fmu]:
    if not paths:
        paths = [p for p in (root / "build" / "fmus", root / "build" / "fmus" / "c") if p.is_dir()]
    files = []
    for p in paths:
        files += sorted(p.glob("*.fmu")) if p.is_dir() else [p]
    fmus = []
    for f in files:
        try:
            fmus.append(Fmu.read(f.resolve()))
        except (zipfile.BadZipFile, KeyError, ET.ParseError, OSError) as exc:
            raise type(exc)(f"{f}: {exc}") from exc
    return fmus


def export_ssp(root: Path, out: Path, sets: list[str] | None = None) -> None:
    """The closed loop as the project exports it (``python -m cosim export-ssp``, with ``--set`` ``sets``: e.g.
    ``plant.fmu=build/fmus/c/ArmPlant.fmu``), in this environment."""
    extra = [a for s in sets or [] for a in ("--set", s)]
    res = subprocess.run([sys.executable, "-m", "cosim", "export-ssp", SCENARIO, str(out), *extra], cwd=str(root),
                         capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"python -m cosim export-ssp {SCENARIO} {' '.join(extra)} failed (exit {res.returncode}):\n"
                         f"{res.stdout}{res.stderr}")


def scenario_timing(root: Path) -> tuple[float, float]:
    sys.path.insert(0, str(root))
    from arm_app.scenarios import build_scenario

    sc = build_scenario(SCENARIO, "mass")
    return sc.t_end, sc.h


def standalone_cmd(host: str, exe: Path, fmu: Fmu, stop: float, step: float) -> Callable[[Path], list[str]]:
    if host == "fmucheck":
        return lambda d: [str(exe), "-h", repr(step), "-s", repr(stop), "-l", "3", "-t", str(d),
                          "-o", str(d / "out.csv"), str(fmu.path)]
    return lambda d: [str(exe), "--interface-type", "cs", "--logging-on", "--log-level", "warning",
                      "--stop-time", repr(stop), "--output-interval", repr(step),
                      "--output-file", str(d / "out.csv"), str(fmu.path)]


def print_table(cells: dict) -> None:
    """One line per host, environment and FMU or system: runs, clean exits, errors, aborts (or why not run)."""
    head = ("host", "env", "FMU / system", "runs", "clean", "errors", "aborts", "short")
    rows = []
    for (unit, col), cell in cells.items():
        if cell.note == "-":
            continue
        host, env = col.split(":")
        counts = ((cell.note, "", "", "", "") if cell.note else
                  (cell.runs, cell.clean, cell.errors, cell.aborts, cell.short))
        rows.append((host, env, unit, *map(str, counts)))
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    print("  ".join(f"{h:{w}s}" if i < 3 else f"{h:>{w}s}" for i, (h, w) in enumerate(zip(head, widths))))
    for r in rows:
        print("  ".join(f"{c:{w}s}" if i < 3 or not c.isdigit() else f"{c:>{w}s}"
                        for i, (c, w) in enumerate(zip(r, widths))))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmus", nargs="*", type=Path, help="FMU files or folders of them (default: the tree's build)")
    ap.add_argument("--runs", type=int, default=20, help="runs per host, FMU and environment (default 20)")
    ap.add_argument("--env", nargs="+", choices=("clean", "normal"), default=["clean"],
                    help="clean: env -i PATH=/usr/bin:/bin; normal: this environment (default: clean)")
    ap.add_argument("--hosts", nargs="+", choices=HOST_NAMES, default=list(HOST_NAMES))
    ap.add_argument("--fmucheck", type=Path, help="fmuCheck program (else $FMUCHECK, else /work/hosts/bin)")
    ap.add_argument("--fmusim", type=Path, help="fmusim program (else $FMUSIM, else /work/hosts/bin)")
    ap.add_argument("--stop", type=float, help="stop time of the standalone runs (default: the FMU's)")
    ap.add_argument("--step", type=float, help="step of the standalone runs (default: the FMU's)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds a run may take (default 300)")
    ap.add_argument("--root", type=Path, default=ROOT, help="project tree whose FMUs and `python -m cosim` run")
    ap.add_argument("--ssp-set", action="append", metavar="NAME=VALUE",
                    help="passed to export-ssp as --set, e.g. plant.fmu=build/fmus/c/ArmPlant.fmu (repeatable)")
    ap.add_argument("--ssp-c", action="store_true",
                    help="the closed loop with every unit's C FMU (build/fmus/c of --root)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    if args.timeout <= 0:
        ap.error(f"--timeout must be positive, got {args.timeout}")
    for opt in ("stop", "step"):
        value = getattr(args, opt)
        if value is not None and not value > 0:
            ap.error(f"--{opt} must be positive, got {value}")
    missing = [p for p in args.fmus if not p.exists()]
    if missing:
        ap.error(f"no such FMU or folder: {', '.join(map(str, missing))}")
    for opt in ("fmucheck", "fmusim"):
        value = getattr(args, opt)
        if value is not None and not (value.is_file() and os.access(value, os.X_OK)):
            ap.error(f"--{opt} {value} is not an executable file")
    root = args.root.resolve()
    if not (root / "cosim" / "__main__.py").is_file():
        ap.error(f"--root {root} is not a project tree (no cosim/__main__.py)")

    try:
        fmus = collect_fmus(args.fmus, root)
    except (zipfile.BadZipFile, KeyError, ET.ParseError, OSError) as exc:
        ap.error(f"cannot read an FMU's modelDescription.xml: {exc}")
    t_end, h = scenario_timing(root)
    ssp_sets = list(args.ssp_set or [])
    if args.ssp_c:
        c_dir = root / "build" / "fmus" / "c"
        ssp_sets += [f"{inst}.fmu={c_dir / (stem + '.fmu')}" for inst, stem in C_UNITS.items()]
        missing = [s.partition("=")[2] for s in ssp_sets if not Path(s.partition("=")[2]).is_file()]
        if missing:
            ap.error(f"--ssp-c: no C FMU {', '.join(missing)} (python build_fmus.py builds them)")
    found = {
        "fmucheck": find_program(args.fmucheck, "FMUCHECK", HOSTS_BIN / "fmuCheck.linux64"),
        "fmusim": find_program(args.fmusim, "FMUSIM", HOSTS_BIN / "fmusim"),
    }
    programs = {name: path for name, (path, _) in found.items()}
    absent = {name: why for name, (path, why) in found.items() if path is None}
    ecos, why = ecos_program()
    if ecos is None:
        absent["ecos"] = why
    if not has_module("libcosimpy"):
        absent["libcosim"] = f"absent (libcosimpy not importable by {sys.executable})"

    print(f"{args.runs} runs per cell, timeout {args.timeout:g} s; clean = env -i PATH={CLEAN_PATH} "
          f"TMPDIR=<run folder>; normal = this environment")
    print(f"fmucheck: {programs['fmucheck'] or absent['fmucheck']}")
    print(f"fmusim:   {programs['fmusim'] or absent['fmusim']}")
    print(f"ecos:     {ecos or absent['ecos']}")
    print(f"libcosim: {absent.get('libcosim', sys.executable + ' -c <libcosimpy script>')}")
    print(f"cosim:    {sys.executable} -m cosim run {SCENARIO} --master fmpy --ssp FILE (cwd {root})")
    print("standalone: " + (f"stop {args.stop}" if args.stop else "the FMU's stop time") + ", " +
          (f"step {args.step}" if args.step else "the FMU's step") + f"; SSP: t_end {t_end} s, h {h} s")
    print("progress: runs/clean/errors/aborts/short", flush=True)

    with tempfile.TemporaryDirectory(prefix="3p_ssp_") as keep:
        ssp = Path(keep) / f"{SCENARIO}.ssp"
        ssp_label = f"{SCENARIO} closed loop (SSP{', C FMUs' if args.ssp_c else ''})"
        if any(x in args.hosts for x in ("ecos", "libcosim", "cosim")):
            export_ssp(root, ssp, ssp_sets)
        cells: dict = {}
        n_steps = int(round(t_end / h))
        for host in args.hosts:
            for env in args.env:
                runner = Runner(env, args.runs, args.timeout)
                col = f"{host}:{env}"
                for f in fmus:
                    cells[f.label, col] = cell = Cell()
                    if host not in ("fmucheck", "fmusim"):
                        cell.note = "-"
                    elif host in absent:
                        cell.note = "absent"
                    elif not f.cosimulation:
                        cell.note = "no CS"
                    elif host == "fmucheck" and f.fmi_version not in ("1.0", "2.0"):
                        cell.note = f"FMI {f.fmi_version} n/a"
                    elif host == "fmusim" and f.fmi_version not in ("1.0", "2.0", "3.0"):
                        cell.note = f"FMI {f.fmi_version} n/a"
                    else:
                        stop = args.stop or f.stop or 1.0
                        step = args.step or f.step or stop / 500
                        cells[f.label, col] = runner.run(host, standalone_cmd(host, programs[host], f, stop, step),
                                                         result=lambda d: d / "out.csv", t_stop=stop, step=step)
                        print(f"  {col:18s} {f.label}: {cells[f.label, col].text()}", flush=True)
                cells[ssp_label, col] = cell = Cell()
                if host in ("fmucheck", "fmusim"):
                    cell.note = "-"
                elif host in absent:
                    cell.note = "absent"
                elif host == "ecos":
                    cells[ssp_label, col] = runner.run(host, lambda d: [
                        str(ecos), "simulate", "--path", str(ssp), "--stopTime", repr(t_end), "--stepSize", repr(h),
                        "-l", "warn", "--parameterSet", "scenario"],
                        result=lambda d: d / f"{SCENARIO}.csv", t_stop=t_end, step=h)
                elif host == "libcosim":
                    cells[ssp_label, col] = runner.run(host, lambda d: [
                        sys.executable, "-c", LIBCOSIM_SCRIPT, str(ssp), repr(h), str(n_steps)])
                else:
                    cells[ssp_label, col] = runner.run(host, lambda d: [
                        sys.executable, "-m", "cosim", "run", "--master", "fmpy", "--ssp", str(ssp),
                        "--out", str(d / "out")], cwd=root,       # the result is named after the file
                        result=lambda d: d / "out" / f"{Path(ssp).stem}.csv", t_stop=t_end, step=h)
                if not cells[ssp_label, col].note:
                    print(f"  {col:18s} {ssp_label}: {cells[ssp_label, col].text()}", flush=True)

    print()
    print_table(cells)
    print()
    for (row, col), cell in cells.items():
        if cell.first_problem:
            print(f"{col} {row}: {cell.first_problem}")
    for host, why in absent.items():
        if host in args.hosts:
            print(f"{host}: {why}")
    total = sum(c.seconds for c in cells.values())
    print(f"{sum(c.runs for c in cells.values())} runs in {total:.0f} s")


if __name__ == "__main__":
    main()
