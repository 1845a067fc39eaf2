"""Repeated runs in third-party hosts: how many processes exit cleanly, abort, fail or stop short.

    python bench/native_exit_check.py --fmucheck /work/hosts/bin/fmuCheck.linux64 --fmusim /work/hosts/bin/fmusim
        [--runs 20] [--fmus DIR] [--env bare|clean|preload] [--hosts fmucheck fmusim ecos libcosim cosim]
        [--root TREE]

``fmucheck``: the FMU Compliance Checker on every FMU (``--runs`` consecutive runs each); a run is
complete when the checker reports no error and its output reaches the FMU's default stop time.
``fmusim``: the Reference-FMUs simulator on every FMU; complete when it logs no error and its CSV reaches
the stop time. ``ecos``: the ecos command line on the exp2 closed loop exported as SSP; complete when its
CSV reaches t_end (ecos may stop one step short). ``libcosim``: libcosimpy (a Python host) on the same SSP,
every step; complete when it made them all. ``cosim``: ``python -m cosim run exp2 --master fmpy`` in the
project tree ``--root`` (default: this one); complete when its CSV reaches t_end. ``--env bare`` runs every
host with nothing but ``PATH=/usr/bin:/bin`` (as ``env -i`` does: a tool started from a desktop or a
service); ``--env clean`` with this environment less ``PYTHONPATH`` and ``LD_PRELOAD``; ``--env preload``
with ``cosim.native.native_environment()`` of ``arm_app.build.fmu_site_dirs()`` (FMUs without the C front).
An abort is an exit by signal
(SIGABRT: 134, SIGSEGV: 139). Prints one line of counts per host and FMU; asserts nothing.
"""
from __future__ import annotations

import argparse
import csv
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arm_app.build import ROOT, ensure_built, fmu_site_dirs
from cosim.native import host_environment, native_environment, run_ecos
from arm_app.scenarios import build_scenario
from arm_app.systems import export_ssp

SCENARIO = "exp2"
BARE = {"PATH": "/usr/bin:/bin"}
LIBCOSIM_RUN = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=int(sys.argv[2]))
n = int(sys.argv[3])
done = sum(bool(ex.step()) for _ in range(n))
print("steps", done, "of", n)
"""


@dataclass
class Tally:
    """Outcomes of the repeated runs of one host on one FMU or system."""

    label: str
    runs: int = 0
    clean: int = 0        # exit 0, complete
    aborts: int = 0       # killed by a signal
    failed: int = 0       # other non-zero exit
    incomplete: int = 0   # exit 0, but errors reported or stopped short
    first_problem: str = ""

    def add(self, returncode: int, complete: bool, output: str) -> None:
        self.runs += 1
        if returncode < 0 or returncode >= 128:
            self.aborts += 1
        elif returncode != 0:
            self.failed += 1
        elif not complete:
            self.incomplete += 1
        else:
            self.clean += 1
            return
        if not self.first_problem:
            tail = output.strip().splitlines()[-1:] or [""]
            self.first_problem = f"exit {returncode}: {tail[0][:160]}"

    def line(self) -> str:
        text = (f"{self.label:42s} runs {self.runs:3d}  clean {self.clean:3d}  aborts {self.aborts:3d}  "
                f"failed {self.failed:3d}  incomplete {self.incomplete:3d}")
        return text + (f"  first problem: {self.first_problem}" if self.first_problem else "")


def last_time(path: Path, column: int = 0) -> float:
    """The time in the last row of a CSV file (-inf if it has no data row)."""
    if not path.exists():
        return float("-inf")
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    try:
        return float(rows[-1][column])
    except (IndexError, ValueError):
        return float("-inf")


def stop_time(fmu: Path) -> float:
    from fmpy import read_model_description

    return float(read_model_description(str(fmu)).defaultExperiment.stopTime)


def check_fmucheck(fmucheck: Path, fmu: Path, runs: int, env: dict) -> Tally:
    tally, t_stop = Tally(f"fmuCheck {fmu.stem}"), stop_time(fmu)
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="fmucheck_") as d:
            out = Path(d) / "out.csv"
            res = subprocess.run([str(fmucheck), "-l", "3", "-t", d, "-o", str(out), str(fmu)], env=env,
                                 capture_output=True, text=True, timeout=600, check=False)
            log = res.stdout + res.stderr
            errors = [int(n) for n in re.findall(r"(\d+) Error\(s\)", log)]
            complete = bool(errors) and max(errors) == 0 and abs(last_time(out) - t_stop) < 1e-9
            tally.add(res.returncode, complete, log)
    return tally


def check_fmusim(fmusim: Path, fmu: Path, runs: int, env: dict) -> Tally:
    tally, t_stop = Tally(f"fmusim {fmu.stem}"), stop_time(fmu)
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="fmusim_") as d:
            out = Path(d) / "out.csv"
            res = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", repr(t_stop),
                                  "--output-interval", "0.001", "--log-level", "error", "--output-file", str(out),
                                  str(fmu.resolve())], env=env, cwd=d, capture_output=True, text=True, timeout=600,
                                 check=False)
            log = res.stdout + res.stderr
            complete = "error" not in log.lower() and abs(last_time(out) - t_stop) < 1e-9
            tally.add(res.returncode, complete, log)
    return tally


def check_libcosim(fmus: dict, runs: int, env: dict) -> Tally:
    sc = build_scenario(SCENARIO, "mass")
    tally = Tally(f"libcosim {SCENARIO} closed loop (SSP)")
    with tempfile.TemporaryDirectory(prefix="libcosim_") as d:
        ssp = export_ssp(sc, Path(d) / f"{SCENARIO}.ssp", fmus)
        for _ in range(runs):
            res = subprocess.run([sys.executable, "-c", LIBCOSIM_RUN, str(ssp), str(int(round(sc.h * 1e9))),
                                  str(sc.n_steps)], env=env, capture_output=True, text=True, timeout=600,
                                 check=False)
            complete = f"steps {sc.n_steps} of {sc.n_steps}" in res.stdout
            tally.add(res.returncode, complete, res.stdout + res.stderr)
    return tally


def check_ecos(fmus: dict, runs: int, env: dict) -> Tally:
    sc = build_scenario(SCENARIO, "mass")
    tally = Tally(f"ecos CLI {SCENARIO} closed loop (SSP)")
    with tempfile.TemporaryDirectory(prefix="ecos_") as d:
        ssp = export_ssp(sc, Path(d) / f"{SCENARIO}.ssp", fmus)
        for i in range(runs):
            cwd = Path(d) / f"run{i}"
            cwd.mkdir()
            res = run_ecos(ssp, sc.t_end, sc.h, cwd, parameter_set="scenario", env=env)
            complete = last_time(cwd / f"{SCENARIO}.csv") >= sc.t_end - 1.01 * sc.h
            tally.add(res.returncode, complete, res.stdout + res.stderr)
    return tally


def check_cosim(root: Path, runs: int, env: dict | None = None) -> Tally:
    sc = build_scenario(SCENARIO, "mass")
    tally = Tally(f"python -m cosim run {SCENARIO} --master fmpy")
    env = {**(os.environ if env is None else env), "PYTHONPATH": str(root)}
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="cosim_") as d:
            res = subprocess.run([sys.executable, "-m", "cosim", "run", SCENARIO, "--master", "fmpy", "--out", d],
                                 cwd=str(root), env=env, capture_output=True, text=True, timeout=600, check=False)
            complete = abs(last_time(Path(d) / f"{SCENARIO}.csv") - sc.t_end) < 1e-9
            tally.add(res.returncode, complete, res.stdout + res.stderr)
    return tally


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmucheck", type=Path, help="the fmuCheck program (needed for --hosts fmucheck)")
    ap.add_argument("--runs", type=int, default=50, help="consecutive runs per host and FMU")
    ap.add_argument("--fmus", type=Path, help="folder of built FMUs (default: build them here if needed)")
    ap.add_argument("--fmusim", type=Path, help="the fmusim program (needed for --hosts fmusim)")
    ap.add_argument("--env", choices=("bare", "clean", "preload"), default="clean")
    ap.add_argument("--hosts", nargs="+", choices=("fmucheck", "fmusim", "ecos", "libcosim", "cosim"),
                    default=["fmucheck", "ecos", "cosim"])
    ap.add_argument("--root", type=Path, default=ROOT, help="project tree whose `python -m cosim` runs")
    args = ap.parse_args(argv)
    if "fmucheck" in args.hosts and (args.fmucheck is None or not args.fmucheck.is_file()):
        ap.error(f"--fmucheck must name the fmuCheck program, got {args.fmucheck}")
    if "fmusim" in args.hosts and (args.fmusim is None or not args.fmusim.is_file()):
        ap.error(f"--fmusim must name the fmusim program, got {args.fmusim}")
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    fmus = ensure_built() if args.fmus is None else {p.stem: p for p in sorted(args.fmus.glob("*.fmu"))}
    env = ({"bare": dict(BARE), "clean": host_environment()}.get(args.env)
           or native_environment(host_environment(), fmu_site_dirs()))
    print(f"{args.runs} consecutive runs each; native hosts with env={args.env} "
          f"(PYTHONPATH={env.get('PYTHONPATH', '<unset>')}, LD_PRELOAD={env.get('LD_PRELOAD', '<unset>')})")
    if "fmucheck" in args.hosts:
        for fmu in fmus.values():
            print(check_fmucheck(args.fmucheck, Path(fmu), args.runs, env).line(), flush=True)
    if "fmusim" in args.hosts:
        for fmu in fmus.values():
            print(check_fmusim(args.fmusim, Path(fmu), args.runs, env).line(), flush=True)
    if "ecos" in args.hosts:
        print(check_ecos(fmus, args.runs, env).line(), flush=True)
    if "libcosim" in args.hosts:
        print(check_libcosim(fmus, args.runs, env).line(), flush=True)
    if "cosim" in args.hosts:
        print(check_cosim(args.root, args.runs, env if args.env == "bare" else None).line(), flush=True)


if __name__ == "__main__":
    main()
