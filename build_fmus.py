"""Build the project's FMUs into build/fmus/: ``python build_fmus.py [--out DIR] [--check] [NAME ...]``.

Writes ArmPlant.fmu, TaskSpaceController.fmu, TaskTrajectory.fmu and JointPidController.fmu (see
``docs/interface.md``), and PinocchioArmPlant.fmu where the ``pin`` package is installed, and the Python-free
C FMUs (c/ArmPlant.fmu, :mod:`arm_app.build_c`) and their FMI 3.0 versions (fmi3/ArmPlant.fmu,
:mod:`arm_app.build_fmi3`); NAME limits the build to those FMUs. Then says whether they
carry the native loader shim (a C compiler and patchelf were found) or, if not, exactly what a non-Python host
needs to run them (``docs/export.md``). ``--check`` runs ``fmpy.validation.validate_fmu`` on each and exits
non-zero on any problem. The logic lives in :mod:`arm_app.build`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from arm_app import build_c, build_fmi3
from arm_app.build import OUT, available, build, carries_shim, host_needs, native_tools, validate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all this machine can)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="validate with fmpy and fail on problems")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.names) - set(available()))
    if unknown:
        ap.error(f"unknown or unavailable FMU(s) {', '.join(unknown)}; this machine builds {', '.join(available())}")
    paths = {n: build(n, args.out) for n in args.names or available()}
    c_paths = {}
    if build_c.find_compiler() is None:
        print("no C FMUs: no C compiler found (set CC or install gcc)")
    else:
        for n in (n for n in paths if n in build_c.C_FMUS):
            try:
                c_paths[f"{n} (C)"] = build_c.build(n, args.out / "c")
            except build_c.CBuildError as exc:
                print(f"no C FMU {n}: {exc}")
            try:
                c_paths[f"{n} (C, FMI 3.0)"] = build_fmi3.build(n, args.out / "fmi3")
            except build_c.CBuildError as exc:
                print(f"no FMI 3.0 C FMU {n}: {exc}")
    for p in (*paths.values(), *c_paths.values()):
        print(f"built {p}")
    if c_paths and build_c.mingw() is None:
        print(f"C FMUs without a win64 binary: {build_c.MINGW} not found (apt-get install gcc-mingw-w64-x86-64)")
    tools = native_tools()
    without = [p.stem for p in paths.values() if not carries_shim(p)]
    if not without:
        print(f"native loader shim compiled with {tools.compiler[0]}: native hosts need no environment")
    else:
        print(f"without the loader shim: {', '.join(without)}")
        print(host_needs(tools.missing or "the loader shim did not build (the warning above says why)"), end="")
    if args.check:
        checked = validate(paths.values())
        checked.update({n: validate([p])[p.stem] for n, p in c_paths.items()})   # the same stems: one at a time
        bad = {n: probs for n, probs in checked.items() if probs}
        for n, probs in bad.items():
            print(f"{n}: {len(probs)} problem(s)")
            for pr in probs:
                print(f"  {pr}")
        if not bad:
            print("fmpy.validation.validate_fmu: no problems")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
