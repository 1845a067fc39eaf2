"""The C compiler of this machine, for the project's native parts (no model, no FMI host).

The one place that decides which compiler builds native code: the FMUs' loader shim
(``cosim/build.py``) and the plant's compiled RK4 step (:mod:`fmu_plant.kernel`).
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sysconfig

__all__ = ["compiler_candidates", "find_compiler", "run"]


def compiler_candidates() -> list[str]:
    """The compiler commands to try, in order: ``$CC`` if set, else Python's own (``sysconfig``'s ``CC``), ``cc``."""
    return [os.environ["CC"]] if os.environ.get("CC") else [sysconfig.get_config_var("CC") or "cc", "cc"]


def find_compiler(candidates=None) -> tuple[str, ...] | None:
    """The first of ``candidates`` (default :func:`compiler_candidates`) whose program is on ``PATH``,
    as a command: the program's full path, then the command's options; None if there is none."""
    candidates = compiler_candidates() if candidates is None else candidates
    found = [cmd for cmd in map(shlex.split, candidates) if cmd and shutil.which(cmd[0])]
    return (shutil.which(found[0][0]), *found[0][1:]) if found else None


def run(cmd, error: type[Exception]) -> str:
    """Run the tool command ``cmd`` and return its output; raise ``error`` naming the command and what went wrong."""
    cmd = [str(c) for c in cmd]
    try:
        res = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise error(f"{shlex.join(cmd)} did not run: {exc}") from exc
    if res.returncode != 0:
        raise error(f"{shlex.join(cmd)} failed ({res.returncode}): {res.stderr.strip()}")
    return res.stdout
