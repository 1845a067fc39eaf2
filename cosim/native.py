"""What a non-Python host (ecos, fmuCheck, ...) needs to run pythonfmu FMUs, and the ``ecos`` command-line
master (``docs/export.md``).

May import: nothing of the project.
"""
from __future__ import annotations

import os
import shlex
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

__all__ = ["NativeHostUnavailable", "native_environment", "host_environment", "ecos_executable", "run_ecos",
           "environment_script", "read_ecos_csv"]

# what a native host must not inherit from this process to prove the FMUs need no set-up
HAND_MADE = ("PYTHONPATH", "LD_PRELOAD")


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


def native_environment(base: dict | None = None, site_dirs: dict[str, list[str]] | None = None) -> dict:
    """``base`` (default: ``os.environ``) plus ``LD_PRELOAD`` and ``PYTHONPATH`` for FMUs without the shim.

    ``PYTHONPATH`` lists the package directories of every FMU (``site_dirs``: FMU name -> the directories
    its third-party packages live in; each one explicitly, since ``PYTHONPATH`` entries do not read ``.pth``
    files), then ``base``'s own.
    """
    env = dict(os.environ if base is None else base)
    lib = str(libpython())
    preload = env.get("LD_PRELOAD", "")
    env["LD_PRELOAD"] = lib if not preload else f"{lib}:{preload}"
    dirs = [d for ds in (site_dirs or {}).values() for d in ds]
    paths = dirs + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


def host_environment(base: dict | None = None) -> dict:
    """``base`` (default: ``os.environ``) without :data:`HAND_MADE`: what FMUs with the shim run in."""
    return {k: v for k, v in (os.environ if base is None else base).items() if k not in HAND_MADE}


def environment_script(site_dirs: dict[str, list[str]]) -> str:
    """Shell lines that set up this machine's environment for a native host running the FMUs ``site_dirs``
    (as :func:`native_environment`) built without the shim."""
    env = native_environment({}, site_dirs)
    lines = ["# for FMUs built without a C compiler (no loader shim); FMUs with the shim need none of this",
             f"# libpython: {env['LD_PRELOAD']}"]
    lines += [f"# {name}: {', '.join(dirs)}" for name, dirs in site_dirs.items()]
    lines += [f"export {k}={shlex.quote(env[k])}" for k in HAND_MADE[::-1]]
    return "\n".join(lines) + "\n"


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
             timeout: float = 600.0, extra=(), env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``ecos simulate`` on an FMU or SSP file; CSV output lands in ``cwd``.

    ``env`` defaults to :func:`host_environment` (no ``PYTHONPATH``, no
    ``LD_PRELOAD``); pass :func:`native_environment` for FMUs without the shim.
    ``TMPDIR`` is set to a temporary directory removed afterwards.
    """
    cmd = [str(ecos_executable()), "simulate", "--path", str(Path(path).resolve()),
           "--stopTime", repr(float(stop_time)), "--stepSize", repr(float(step_size)), "-l", "warn", *extra]
    if parameter_set:
        cmd += ["--parameterSet", parameter_set]
    # ecos extracts the SSP under TMPDIR and leaves it there: a directory of our own, removed afterwards
    with tempfile.TemporaryDirectory(prefix="ecos_tmp_") as tmp:
        env = {**(host_environment() if env is None else env), "TMPDIR": tmp}
        return subprocess.run(cmd, cwd=str(cwd), env=env, capture_output=True, text=True, timeout=timeout,
                              check=False)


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
