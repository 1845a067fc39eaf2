"""Writing a file whole or not at all (:func:`atomic_write`), shared by every layer that writes results,
FMUs, SSP files and compiled code. Imports nothing of the project.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "new_file_mode"]


def new_file_mode() -> int:
    """The permissions of an ordinary new file (``0o666`` less the umask), not ``mkstemp``'s ``0o600``."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write(path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to write a temporary file beside ``path`` (its own name, so that processes writing
    the same ``path`` at once never share one), then rename it over ``path`` in one step (``os.replace``):
    a reader sees the old file or the whole new one, never a part. On any exception the temporary file is
    removed and ``path`` is left as it was; the exception propagates. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
