"""FMU files as the master reads them, of either FMI version: the archive checked before anything is extracted
(:func:`check_archive`, :func:`extract_archive`), the model description (:func:`read_description`) and the
scalar view of an FMI 3.0 one (:func:`scalar_view`: an array ``q`` of 3 elements is seen as the scalars ``q[1]``
.. ``q[3]``), and the errors :class:`FmuLoadError`, :class:`ArchiveError`. The archive limits and why:
``docs/cosim.md``.

Imports: FMPy.
"""
from __future__ import annotations

import copy
import zipfile
from pathlib import Path, PurePosixPath

from fmpy import read_model_description

__all__ = ["FmuLoadError", "ArchiveError", "read_description", "fmi3_view", "is_fmi3", "scalar_view", "array_size",
           "TYPES", "check_archive", "extract_archive", "MAX_ENTRIES", "MAX_ENTRY_BYTES", "MAX_TOTAL_BYTES"]

MAX_ENTRIES = 100_000
MAX_ENTRY_BYTES = 1 << 30        # 1 GiB uncompressed per entry
MAX_TOTAL_BYTES = 4 << 30        # 4 GiB uncompressed in all


# FMI 3.0 type -> the master's type name: the FMI 2.0 types where FMI 3.0 has the same (Float64 is Real, Int32 is
# Integer); the others keep their FMI 3.0 names (the exchange moves Reals only; they can be set and read by name)
TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
         "Enumeration": "Enumeration"}
class ArchiveError(ValueError):
    """A zip archive (FMU or SSP) that is unreadable or unsafe to extract."""


class FmuLoadError(ValueError):
    """An FMU file that cannot be loaded: the message names the file and the reason."""


def check_archive(z: zipfile.ZipFile, max_entries: int = MAX_ENTRIES, max_entry_bytes: int = MAX_ENTRY_BYTES,
                  max_total_bytes: int = MAX_TOTAL_BYTES) -> list[str]:
    """What makes the open archive ``z`` unsafe to extract (an empty list if nothing).

    An entry name must be relative, use ``/``, and stay inside the target
    directory (no ``..`` part, no drive); the declared uncompressed sizes are
    bounded per entry and in total, and so is the number of entries.
    """
    problems = []
    infos = z.infolist()
    if len(infos) > max_entries:
        return [f"{len(infos)} entries (at most {max_entries})"]
    total = 0
    for info in infos:
        name = info.filename
        parts = PurePosixPath(name).parts
        if not name or "\\" in name or name.startswith("/") or ".." in parts or (parts and ":" in parts[0]):
            problems.append(f"entry {name!r} would be extracted outside the archive's directory")
        if info.file_size > max_entry_bytes:
            problems.append(f"entry {name!r} declares {info.file_size} bytes uncompressed "
                            f"(at most {max_entry_bytes} per entry)")
        total += info.file_size
    if total > max_total_bytes:
        problems.append(f"{total} bytes uncompressed in all (at most {max_total_bytes})")
    return problems


def extract_archive(path, dest, **limits) -> Path:
    """Extract the zip archive ``path`` into ``dest`` after :func:`check_archive`; :class:`ArchiveError` if not."""
    try:
        with zipfile.ZipFile(path) as z:
            problems = check_archive(z, **limits)
            if problems:
                raise ArchiveError(f"{path}: unsafe archive: {'; '.join(problems)}")
            z.extractall(dest)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
        raise ArchiveError(f"{path}: not a readable zip archive ({exc})") from None
    return Path(dest)


def _require_zip_file(path: Path, what: str) -> None:
    if not path.exists():
        raise FmuLoadError(f"{what} {path} does not exist")
    if path.is_dir():
        raise FmuLoadError(f"{what} {path} is a directory, not a file")
    if not zipfile.is_zipfile(path):
        raise FmuLoadError(f"{what} {path} is not a zip archive (empty, truncated or another format)")


def read_description(path):
    """The model description of the co-simulation FMU ``path`` (:class:`FmuLoadError` naming why not)."""
    path = Path(path)
    _require_zip_file(path, "FMU")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises many types for a broken archive or XML
        raise FmuLoadError(f"FMU {path}: cannot read its modelDescription.xml ({type(exc).__name__}: {exc})") \
            from None
    if md.coSimulation is None:
        raise FmuLoadError(f"FMU {path} is not a co-simulation FMU")
    return fmi3_view(md)


def fmi3_view(md):
    """An FMI 3.0 model description as the master sees it (:func:`scalar_view`); others unchanged."""
    return scalar_view(md) if is_fmi3(md) and not hasattr(md, "fmi3") else md



def is_fmi3(md) -> bool:
    return str(getattr(md, "fmiVersion", "")).startswith("3.")


def array_size(v) -> int:
    n = 1
    for d in v.dimensions:
        if d.start is None:
            raise FmuLoadError(f"FMI 3.0 variable {v.name!r}: an array whose size is a structural parameter "
                               "(Dimension valueReference) is not supported")
        n *= int(d.start)
    return n


def _slots(cls):
    for c in cls.__mro__:
        yield from (n for n in getattr(c, "__slots__", ()) if n not in ("__weakref__", "__dict__"))


def _view_of(md):
    """A copy of ``md`` (FMPy's ModelDescription has ``__slots__``) in a subclass that can hold the view's extras."""
    view_type = _VIEW_TYPES.get(type(md))
    if view_type is None:
        view_type = _VIEW_TYPES[type(md)] = type("ScalarView", (type(md),), {"__module__": __name__})
    view = object.__new__(view_type)
    for name in _slots(type(md)):
        if hasattr(md, name):
            setattr(view, name, getattr(md, name))
    return view


_VIEW_TYPES: dict = {}


def scalar_view(md):
    """The FMI 3.0 model description ``md`` as the master sees it (see the module docstring). The result is a copy
    whose ``modelVariables`` are scalars with pseudo value references 0, 1, ...; ``fmi3`` is ``md`` and
    ``fmi3_elements[k]`` is ``(array variable, element index)`` of pseudo value reference ``k``."""
    view = _view_of(md)
    scalars, elements, by_array = [], [], {}
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        try:
            n = array_size(v)
        except FmuLoadError as exc:
            raise FmuLoadError(f"FMU {md.modelName}: {exc}") from None
        starts = v.start.split() if (v.start is not None and n > 1 and v.type != "String") else None
        names = [v.name] if not v.dimensions else [f"{v.name}[{i}]" for i in range(1, n + 1)]
        by_array[v.name] = []
        for i, name in enumerate(names):
            s = copy.copy(v)
            s.name, s.valueReference, s.type = name, len(elements), TYPES.get(v.type, v.type)
            s.dimensions, s.shape = [], ()
            if starts is not None:
                s.start = starts[i] if i < len(starts) else starts[-1]   # one start value for every element
            by_array[v.name].append(s)
            scalars.append(s)
            elements.append((v, i))
    outputs = []
    for u in md.outputs:
        deps = None if u.dependencies is None else [s for d in u.dependencies for s in by_array.get(d.name, [])]
        for s in by_array.get(u.variable.name, []):
            e = copy.copy(u)
            e.variable, e.dependencies = s, deps
            outputs.append(e)
    view.modelVariables, view.outputs, view.fmi3, view.fmi3_elements = scalars, outputs, md, elements
    return view
