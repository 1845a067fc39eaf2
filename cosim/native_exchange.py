"""The master's stepping loop compiled: ``cosim/exchange.c`` over an exchange plan.

Holds :class:`NativeExchange` (the same plan's calls, in order, on the same buffer, a block of steps per call
from Python; the results are the Python loop's to the bit), its operations and :func:`unavailable` (why the
master falls back to its Python loop). How it is built and cached, and what it costs: ``docs/cosim.md``
("Performance").

Imports: :mod:`fmu_common.toolchain`, numpy.
"""
from __future__ import annotations

import ctypes
import functools
import os
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_common.toolchain import build_library, cached_build, checkout_build_dir, find_compiler

SOURCE = Path(__file__).with_name("exchange.c")
OP_GET, OP_SET, OP_SET_GATHERED = 0, 1, 2
NO_FAILURE, DO_STEP_FAILED = -1, -2

__all__ = ["NativeOp", "NativeExchange", "unavailable", "library", "function_address", "OP_GET", "OP_SET",
           "OP_SET_GATHERED", "NO_FAILURE", "DO_STEP_FAILED"]


class LoopBuildError(RuntimeError):
    """The compiler did not build the stepping loop (the message names the command and its error)."""


class _Op(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("unit", ctypes.c_int), ("refs", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("offset", ctypes.c_size_t), ("sources", ctypes.c_void_p), ("scratch", ctypes.c_void_p)]


class _Plan(ctypes.Structure):
    _fields_ = [("n_units", ctypes.c_int), ("components", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("set_real", ctypes.c_void_p), ("do_step", ctypes.c_void_p), ("n_ops", ctypes.c_int),
                ("ops", ctypes.c_void_p), ("values", ctypes.c_void_p), ("n_recorded", ctypes.c_int),
                ("recorded", ctypes.c_void_p)]


@dataclass(frozen=True)
class NativeOp:
    """One operation of the exchange as the compiled loop executes it (made by :func:`cosim.master.make_plan`).

    ``kind`` is :data:`OP_GET` (``fmi2GetReal`` into ``values[offset:offset + n]``),
    :data:`OP_SET` (``fmi2SetReal`` from ``values[offset:offset + n]``) or
    :data:`OP_SET_GATHERED` (``fmi2SetReal`` from ``scratch``, filled with
    ``values[sources[i]]``); ``refs`` is the ctypes array of value references.
    """

    kind: int
    refs: ctypes.Array
    offset: int = 0
    sources: tuple = ()
    scratch: ctypes.Array | None = None


FLAGS = ("-shared", "-fPIC", "-O2", "-Wall", "-fno-fast-math", "-ffp-contract=off")


def _cache_dirs() -> list[Path]:
    """``build/native`` of a source checkout, then the user's cache directory."""
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cosim-native"
    return [d for d in (checkout_build_dir("native"), user) if d is not None]


@functools.cache
def _compiled() -> tuple[tuple | None, str]:
    """((run releasing the GIL, run holding it), '') or (None, why not); compiled at most once per
    source, compile command and platform."""
    compiler = find_compiler()
    if compiler is None:
        return None, "no C compiler found (the master steps in Python)"
    try:
        source = SOURCE.read_bytes()
    except OSError as exc:
        return None, f"the stepping loop's source is missing ({exc.strerror}: {SOURCE})"
    identity = repr((compiler, FLAGS, sys.platform, platform.machine(), sys.version_info[:2])).encode()

    def load(lib: Path) -> tuple:
        runs = tuple(kind(str(lib)).exchange_run for kind in (ctypes.CDLL, ctypes.PyDLL))
        for f in runs:
            f.argtypes = [ctypes.POINTER(_Plan), ctypes.c_double, ctypes.c_double, ctypes.c_long, ctypes.c_long,
                          ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_long)]
            f.restype = ctypes.c_int
        return runs

    runs, problems = cached_build(_cache_dirs(), "exchange", source + identity, ".so",
                                  lambda lib: build_library(compiler, FLAGS, [SOURCE], lib, LoopBuildError), load,
                                  (LoopBuildError,))
    if runs is None:
        return None, "cannot compile the stepping loop: " + "; ".join(problems)
    return runs, ""


def library() -> tuple | None:
    """The compiled loop's ``exchange_run`` as (releasing Python's GIL, holding it), compiled on first use;
    None if it cannot be: :func:`unavailable` says why."""
    return _compiled()[0]


def unavailable() -> str:
    """Why the compiled loop cannot be used here, '' if it can."""
    return _compiled()[1]


def function_address(f) -> int | None:
    """The C address of a ctypes function (a library's function or a ``CFUNCTYPE`` callback), else None
    (a Python callable cannot be called from the compiled loop)."""
    try:
        return ctypes.cast(f, ctypes.c_void_p).value
    except (ctypes.ArgumentError, TypeError):
        return None


class NativeExchange:
    """An exchange plan bound to the compiled loop: :meth:`run` executes a block of steps.

    Parameters
    ----------
    units : list of :class:`cosim.master.RawCalls`
        Each unit's ``component`` and its ctypes functions ``get_real``, ``set_real``, ``do_step``
        of the FMU library, in the order their ``fmi2DoStep`` is called.
    ops : list of (unit index, :class:`NativeOp`)
        The exchange after the steps, in order.
    values : ctypes array of double
        The plan's buffer (every operation reads or writes it).
    recorded : list of int
        Indices into ``values`` of the recorded variables.
    hold_gil : bool
        Keep Python's GIL during a block. Every call into a pythonfmu FMU takes the GIL
        again at once (``PyGILState_Ensure``), so for such units holding it saves a
        release and an acquisition per call; for units of native code, releasing it
        lets the process's other Python threads run while they compute.
    """

    def __init__(self, units, ops, values, recorded, hold_gil: bool = False) -> None:
        runs = library()
        if runs is None:
            raise RuntimeError(unavailable())
        self._run = runs[bool(hold_gil)]
        self._units = list(units)             # the functions the loop calls (callbacks included) stay alive
        n = len(self._units)
        ptrs = ctypes.c_void_p * n
        self._components = ptrs(*[u.component.value for u in self._units])
        self._get, self._set, self._step = (ptrs(*[function_address(getattr(u, f)) for u in self._units])
                                            for f in ("get_real", "set_real", "do_step"))
        self._sources = [(ctypes.c_size_t * len(op.sources))(*op.sources) if op.sources else None for _, op in ops]
        self._ops = (_Op * max(len(ops), 1))()
        self._keep = [op for _, op in ops]       # the refs and scratch arrays the structures point into
        for slot, (unit, op), sources in zip(self._ops, ops, self._sources):
            slot.kind, slot.unit, slot.n, slot.offset = op.kind, unit, len(op.refs), op.offset
            slot.refs = ctypes.addressof(op.refs)
            slot.sources = ctypes.addressof(sources) if sources is not None else None
            slot.scratch = ctypes.addressof(op.scratch) if op.scratch is not None else None
        self._recorded = (ctypes.c_size_t * max(len(recorded), 1))(*recorded)
        self._values = values
        self.width = len(recorded) + 1
        self._plan = _Plan(n, ctypes.addressof(self._components), ctypes.addressof(self._get),
                           ctypes.addressof(self._set), ctypes.addressof(self._step), len(ops),
                           ctypes.addressof(self._ops), ctypes.addressof(values), len(recorded),
                           ctypes.addressof(self._recorded))
        self.statuses = (ctypes.c_int * max(n, 1))()
        self._done = ctypes.c_long(0)

    @property
    def done(self) -> int:
        """Steps completed by the last (or the running) :meth:`run`: its first rows that are complete, also
        when that call was interrupted (an exception raised by a signal handler as it returned)."""
        return self._done.value

    def run(self, t0: float, h: float, n0: int, rows: np.ndarray) -> int:
        """Steps ``n0 .. n0 + len(rows) - 1`` from ``t_n = t0 + n h``; row ``k`` gets ``t_{n0+k+1}`` and the
        recorded values after step ``n0 + k``; :attr:`done` counts the steps completed.

        Returns
        -------
        int
            :data:`NO_FAILURE`, :data:`DO_STEP_FAILED` (:attr:`statuses` holds every unit's doStep
            status) or the index of the failed operation (``statuses[0]`` its status).
        """
        if rows.dtype != np.float64 or not rows.flags.c_contiguous or rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows must be a C-contiguous float64 array of {self.width} columns")
        self._done.value = 0
        return self._run(ctypes.byref(self._plan), t0, h, n0, rows.shape[0], rows.ctypes.data, self.statuses,
                         ctypes.byref(self._done))
