"""What pythonfmu 0.7 leaves out or gets wrong, filled from the Python side: the host's logger reached through the
memory layout of pythonfmu's C++ logger (:class:`HostLogger`), the script module's globals kept alive
(:func:`keep_script_globals`) and ``sys.path`` kept from growing (:func:`tidy_sys_path`). Why:
``docs/reliability.md`` and ``docs/interface.md``.

Imports only the standard library (ctypes).
"""
from __future__ import annotations

import ctypes
import os
import sys

__all__ = ["HostLogger", "keep_script_globals", "tidy_sys_path"]

# references taken back from pythonfmu 0.7 (keep_script_globals): one per instantiation
_SCRIPT_GLOBALS: list[dict] = []


class _CallbackFunctions(ctypes.Structure):
    """``fmi2CallbackFunctions`` (FMI 2.0, fmi2FunctionTypes.h)."""
    _fields_ = [("logger", ctypes.c_void_p), ("allocateMemory", ctypes.c_void_p),
                ("freeMemory", ctypes.c_void_p), ("stepFinished", ctypes.c_void_p),
                ("componentEnvironment", ctypes.c_void_p)]


_LOGGER_T = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                             ctypes.c_char_p, ctypes.c_char_p)


def _library_ranges(name_part: str) -> list[tuple[int, int]]:
    ranges = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                if name_part in line:
                    lo, hi = line.split()[0].split("-")
                    ranges.append((int(lo, 16), int(hi, 16)))
    except OSError:
        pass
    return ranges


class HostLogger:
    """Calls the host's ``fmi2CallbackLogger`` directly, bypassing pythonfmu's debug filter.

    pythonfmu 0.7 passes the address of its C++ logger (``Fmi2Logger``: vptr,
    ``bool debugLogging_``, ``std::string instanceName_``, ``std::vector categories_``,
    ``const fmi2CallbackFunctions* f_``) as the ``logger`` keyword. The layout is
    used only after two checks: the vtable pointer lies in the FMU's own shared
    library, and the ``std::string`` at offset 16 holds this instance's name.
    Otherwise :attr:`available` is False and messages go to pythonfmu's queue
    (logged only with debug logging on).
    """

    def __init__(self, logger_address, instance_name: str, model_identifier: str) -> None:
        self.available = False
        self._fn = None
        self._env = None
        self._name = instance_name.encode()
        try:
            self._attach(int(logger_address), model_identifier)
        except (TypeError, ValueError, OSError):  # pragma: no cover - defensive
            self.available = False

    def _attach(self, base: int, model_identifier: str) -> None:
        if base == 0:
            return
        ranges = _library_ranges(f"/{model_identifier}.so") + _library_ranges(f"/{model_identifier}_pythonfmu.so")
        vptr = ctypes.c_void_p.from_address(base).value or 0
        if not any(lo <= vptr < hi for lo, hi in ranges):
            return
        data = ctypes.c_void_p.from_address(base + 16).value
        size = ctypes.c_size_t.from_address(base + 24).value
        if size != len(self._name) or not data or ctypes.string_at(data, size) != self._name:
            return
        f = ctypes.c_void_p.from_address(base + 72).value
        if not f:
            return
        cb = _CallbackFunctions.from_address(f)
        if not cb.logger:
            return
        self._fn = _LOGGER_T(cb.logger)
        self._env = cb.componentEnvironment
        self.available = True

    def __call__(self, status: int, category: str, message: str) -> bool:
        if not self.available:
            return False
        # the message is a printf format for the host: escape '%'
        self._fn(self._env, self._name, int(status), category.encode(), message.replace("%", "%%").encode())
        return True



def keep_script_globals(cls) -> None:
    """Take back the reference to the script module's globals that pythonfmu 0.7 drops (call it from
    ``__init_subclass__`` of the slave base).

    At every instantiation pythonfmu's ``findClass`` executes the FMU script again in
    the module's dict and then ``Py_DECREF``s that dict, a borrowed reference
    (``PyModule_GetDict``). Unless something created by that execution keeps the dict
    alive (a method does), the module's globals are freed after a few instantiations and
    the next one fails or crashes. The class statement executed there runs this hook:
    it keeps one reference per execution, so the count stays balanced whatever the
    script's class body holds.
    """
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _SCRIPT_GLOBALS.append(module.__dict__)


_RESOURCE_DIRS: set = set()       # the resource directories pythonfmu put on sys.path in this process


def tidy_sys_path(resources) -> None:
    """Keep ``sys.path`` from growing with instantiations: pythonfmu 0.7 inserts the resource directory at
    ``sys.path[0]`` at every ``fmi2Instantiate``. The first of equal entries is kept, and the resource
    directories of earlier instances that no longer exist (an FMU unpacked, run and removed) are dropped."""
    if isinstance(resources, str) and resources:
        _RESOURCE_DIRS.add(resources)
    gone = {d for d in _RESOURCE_DIRS if d != resources and not os.path.isdir(d)}
    _RESOURCE_DIRS.difference_update(gone)
    seen: set = set()
    kept = []
    for entry in sys.path:
        try:
            if entry in seen or entry in gone:
                continue
            seen.add(entry)
        except TypeError:                        # an unhashable entry: keep it as it is
            pass
        kept.append(entry)
    if len(kept) != len(sys.path):
        sys.path[:] = kept
