"""The C compiler of this machine, for the project's native parts (no model, no FMI host).

The one place that decides which compiler builds native code and how a library is built
into a cache (:func:`cached_build`): the FMUs' C front (:mod:`fmu_common.build_pythonfmu`), the generated
modules (:mod:`fmu_common.codegen`) and the master's stepping loop (:mod:`cosim.native_exchange`);
and how an object holding compiled functions pickles (:class:`ProcessLocal`).

Imports: :mod:`fmu_common.files`.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sysconfig
from collections.abc import Callable, Sequence
from pathlib import Path

from .files import atomic_write

__all__ = ["compiler_candidates", "find_compiler", "run", "build_library", "cached_build", "compiler_identity",
           "checkout_build_dir", "ProcessLocal"]


class ProcessLocal:
    """A mixin for an object holding compiled functions, which belong to this process (modules loaded from
    files): a pickle leaves the attributes :attr:`PROCESS_LOCAL` out, and :meth:`_load_kernels` finds them
    again where it is unpickled (the subclass sets them there, in ``__init__`` too)."""

    PROCESS_LOCAL: tuple = ()

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self.PROCESS_LOCAL}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._load_kernels()

    def _load_kernels(self) -> None:  # pragma: no cover - subclasses override
        raise NotImplementedError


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


def build_library(compiler, flags, sources, target: Path, error: type[Exception], libs=()) -> Path:
    """Compile ``sources`` with ``compiler`` and ``flags`` into the shared library ``target``, atomically
    (:func:`fmu_common.files.atomic_write`), so that processes building at the same time never load a partial
    file. Raises ``error`` (:func:`run`) if it fails."""
    return atomic_write(target, lambda tmp: run([*compiler, *flags, "-o", tmp, *sources, *libs], error))


def compiler_identity(compiler) -> str:
    """What a cached build depends on besides its source: the compile command and the size and time of
    its program, so that a changed compiler builds again."""
    st = os.stat(compiler[0])
    return "\n".join((*compiler, str(st.st_size), str(st.st_mtime_ns)))


def cached_build(dirs: Sequence[Path], stem: str, key: str | bytes, suffix: str, build: Callable[[Path], object],
                 load: Callable[[Path], object], errors: tuple = (OSError,)) -> tuple[object, list[str]]:
    """The one build cache: ``load`` of the file ``<stem>-<digest of key><suffix>`` in the first of ``dirs``
    where it exists or ``build`` makes it (atomically: :func:`build_library`).

    Returns ``(what load returned, [])``, or ``(None, [why, per directory])`` where an exception of
    ``errors`` (or ``OSError``) ended every directory's attempt.
    """
    key = key.encode() if isinstance(key, str) else key
    name = f"{stem}-{hashlib.sha256(key).hexdigest()[:16]}{suffix}"
    problems = []
    for d in dirs:
        path = Path(d) / name
        try:
            if not path.is_file():
                build(path)
            return load(path), []
        except (OSError, *errors) as exc:
            problems.append(f"{d}: {exc}")
    return None, problems


def checkout_build_dir(name: str) -> Path | None:
    """``build/<name>`` of the source checkout the project runs from (its ``pyproject.toml`` beside the
    packages); None elsewhere (an installed package, a copy inside an FMU, an unreadable directory)."""
    root = Path(__file__).resolve().parents[1]
    try:
        return root / "build" / name if (root / "pyproject.toml").is_file() else None
    except OSError:
        return None
