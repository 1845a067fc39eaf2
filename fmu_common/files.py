"""Writing a file whole or not at all, shared by every layer that writes results, FMUs, SSP files and compiled
code: :func:`atomic_write` (a writer of a path) and :class:`AtomicFile` (a file object, streamed). Imports nothing
of the project.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "AtomicFile", "new_file_mode", "temporary_prefix"]


def new_file_mode() -> int:
    """The permissions of an ordinary new file (``0o666`` less the umask), not ``mkstemp``'s ``0o600``."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def temporary_prefix(path) -> str:
    """The start of the name of a temporary file of ``path``: ``.NAME.PID.`` (the full name is
    ``.NAME.PID.XXXXXXXX.tmp``), so that a writer's temporaries are found by their target and their process."""
    return f".{Path(path).name}.{os.getpid()}."


def _temporary(path: Path) -> tuple[int, Path]:
    """A new temporary file beside ``path`` (its directory created), named :func:`temporary_prefix`, with an
    ordinary file's permissions (:func:`new_file_mode`): its descriptor and its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=temporary_prefix(path), suffix=".tmp")
    try:
        os.chmod(name, new_file_mode())
    except BaseException:
        os.close(fd)
        os.unlink(name)
        raise
    return fd, Path(name)


def atomic_write(path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to write a temporary file beside ``path`` (its own name, so that processes writing
    the same ``path`` at once never share one), then rename it over ``path`` in one step (``os.replace``):
    a reader sees the old file or the whole new one, never a part. On any exception the temporary file is
    removed and ``path`` is left as it was; the exception propagates. Returns ``path``."""
    path = Path(path)
    fd, tmp = _temporary(path)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, new_file_mode())           # a writer that replaced the file made it anew
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


class AtomicFile:
    """A file object (:attr:`file`, opened with ``mode``) on a temporary file beside ``path``, as
    :func:`atomic_write`'s, for a file written as it goes: :meth:`commit` renames it over ``path`` (or a target
    beside it) in one step, :meth:`discard` removes it; until then ``path`` is as it was.

    As a context manager it gives :attr:`file`, committed where the block ends and discarded where it raises
    (the exception propagates)."""

    def __init__(self, path, mode: str = "wb", **kwargs) -> None:
        self.path = Path(path)
        fd, self.tmp = _temporary(self.path)
        try:
            self.file = os.fdopen(fd, mode, **kwargs)
        except BaseException:
            os.close(fd)
            self.tmp.unlink(missing_ok=True)
            raise

    def commit(self, target=None) -> Path:
        """Close :attr:`file` and rename the temporary file over ``target`` (None: :attr:`path`); returns it."""
        target = self.path if target is None else Path(target)
        self.file.close()
        os.replace(self.tmp, target)
        return target

    def discard(self) -> None:
        """Close :attr:`file` and remove the temporary file (where it is still there)."""
        try:
            self.file.close()
        finally:
            self.tmp.unlink(missing_ok=True)

    def __enter__(self):
        return self.file

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:
            self.discard()
            return
        try:
            self.commit()
        except BaseException:
            self.tmp.unlink(missing_ok=True)
            raise
