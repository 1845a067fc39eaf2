"""Bootstrap of an FMU's embedded interpreter: the build machine's package directories, before numpy.

Importing it (the first line of every slave script) adds the directories listed in the FMU's
``site_dirs.txt`` with :func:`site.addsitedir`; out of an FMU it does nothing. What a target machine needs and
why: ``docs/export.md``.

Imports: the standard library only.
"""
from __future__ import annotations

import os
import site
import sys
from pathlib import Path

__all__ = ["SITE_DIRS", "add_site_dirs", "listed_dirs"]

SITE_DIRS = Path(__file__).with_name("site_dirs.txt")


def listed_dirs(listing: Path = SITE_DIRS) -> list[str]:
    """The directories in ``listing`` (none if the file is absent)."""
    if not listing.is_file():
        return []
    return [line for line in listing.read_text(encoding="utf-8").splitlines() if line.strip()]


def add_site_dirs(dirs) -> list[str]:
    """Add each existing directory of ``dirs`` missing from ``sys.path`` (compared resolved) as a site directory.

    Returns the entries added to ``sys.path`` (the directories and what their
    ``.pth`` files named), in their new order.
    """
    own = set(site.getsitepackages())
    added: list[str] = []
    for d in dirs:
        # the same directory under another name (a symlinked prefix) counts as present
        if not Path(d).is_dir() or os.path.realpath(d) in {os.path.realpath(p) for p in sys.path if p}:
            continue
        before = list(sys.path)
        site.addsitedir(d)
        new = [p for p in sys.path if p not in before]
        at = next((i for i, p in enumerate(before) if p in own), len(before))
        sys.path[:] = before[:at] + new + before[at:]
        added += new
    return added


add_site_dirs(listed_dirs())
