"""Build the project's FMUs into build/fmus/: ``python build_fmus.py [--out DIR] [--check]``.

Writes ArmPlant.fmu, TaskSpaceController.fmu and TaskTrajectory.fmu (see
``docs/interface.md``), and PinocchioArmPlant.fmu where the ``pin`` package is installed. ``--check`` runs ``fmpy.validation.validate_fmu`` on each
and exits non-zero on any problem. The logic lives in :mod:`cosim.build`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cosim.build import OUT, available, build, validate  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="validate with fmpy and fail on problems")
    args = ap.parse_args(argv)
    paths = {n: build(n, args.out) for n in available()}
    for p in paths.values():
        print(f"built {p}")
    if args.check:
        bad = {n: probs for n, probs in validate(paths.values()).items() if probs}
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
