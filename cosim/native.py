"""What a non-Python host needs to run the FMUs, and the ``ecos`` command-line master.

pythonfmu's shared library embeds CPython but leaves its symbols unresolved: a
host that is not itself Python must preload ``libpython3.x.so`` and put a
``site-packages`` that holds numpy on ``PYTHONPATH`` (the FMUs bundle the
project's own packages and pythonfmu, not numpy).
"""
from __future__ import annotations

import os
import shlex
import shutil
import stat
import subprocess
import sys
import sysconfig
from pathlib import Path

__all__ = ["NativeHostUnavailable", "native_environment", "ecos_executable", "run_ecos", "environment_script",
           "read_ecos_csv"]


class NativeHostUnavailable(RuntimeError):
    """The machine lacks something a native host needs (named in the message)."""


def libpython() -> Path:
    """The shared CPython library of this interpreter."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (".so" in name or name.endswith(".dylib")):
            p = Path(libdir) / name
            if p.exists():
                return p.resolve()
    raise NativeHostUnavailable(
        f"this Python ({sys.executable}) has no shared libpython in {libdir!r}: "
        "a native host cannot load the FMUs; use a Python built with --enable-shared")


def numpy_path() -> Path:
    """The site-packages folder that holds numpy for this interpreter."""
    import numpy

    return Path(numpy.__file__).resolve().parents[1]


def native_environment(base: dict | None = None) -> dict:
    """``base`` (default: ``os.environ``) plus ``LD_PRELOAD`` and ``PYTHONPATH`` for a native host."""
    env = dict(os.environ if base is None else base)
    lib = str(libpython())
    preload = env.get("LD_PRELOAD", "")
    env["LD_PRELOAD"] = lib if not preload else f"{lib}:{preload}"
    paths = [str(numpy_path())] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


def environment_script() -> str:
    """Shell lines that set up this machine's environment for a native FMU host."""
    env = native_environment({})
    return "\n".join(f"export {k}={shlex.quote(env[k])}" for k in ("LD_PRELOAD", "PYTHONPATH")) + "\n"


def ecos_executable() -> Path:
    """The ``ecos`` program shipped in the ecospy wheel (made executable if the wheel lost the bit)."""
    try:
        import ecospy
    except ImportError as exc:
        raise NativeHostUnavailable("ecospy is not installed (pip install ecospy)") from exc
    exe = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not exe.exists():
        raise NativeHostUnavailable(f"ecospy has no Linux 'ecos' program at {exe}")
    if not os.access(exe, os.X_OK):
        # the py3-none-any wheel installs its binaries without the executable bit
        exe.chmod(exe.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    missing = _missing_libraries(exe)
    if missing:
        raise NativeHostUnavailable(f"{exe} cannot load {', '.join(missing)} (on Debian: apt-get install libtbb12)")
    return exe


def _missing_libraries(exe: Path) -> list[str]:
    ldd = shutil.which("ldd")
    if not ldd:
        return []
    out = subprocess.run([ldd, str(exe)], capture_output=True, text=True).stdout
    return [line.split()[0] for line in out.splitlines() if "not found" in line]


def run_ecos(path, stop_time: float, step_size: float, cwd, parameter_set: str | None = None,
             timeout: float = 600.0, extra=()) -> subprocess.CompletedProcess:
    """Run ``ecos simulate`` on an FMU or SSP file; CSV output lands in ``cwd``."""
    cmd = [str(ecos_executable()), "simulate", "--path", str(Path(path).resolve()),
           "--stopTime", repr(float(stop_time)), "--stepSize", repr(float(step_size)), "-l", "warn", *extra]
    if parameter_set:
        cmd += ["--parameterSet", parameter_set]
    return subprocess.run(cmd, cwd=str(cwd), env=native_environment(), capture_output=True, text=True,
                          timeout=timeout)


def read_ecos_csv(path) -> dict:
    """An ecos CSV as ``{"instance.variable": numpy array}`` (plus ``time``).

    ecos writes 6 significant digits: use these files for plots, not for comparisons.
    """
    import csv

    import numpy as np

    with open(path) as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader)]
        rows = [[c.strip() for c in row] for row in reader if row]
    out = {}
    for j, h in enumerate(header):
        if "::" in h:
            inst, rest = h.split("::", 1)
            name, kind = rest.rsplit("[", 1)
            key = f"{inst}.{name}"
            if kind.startswith(("REAL", "INT")):
                out[key] = np.array([float(r[j]) for r in rows])
            else:
                out[key] = [r[j] for r in rows]
        elif h == "time":
            out["time"] = np.array([float(r[j]) for r in rows])
    return out
