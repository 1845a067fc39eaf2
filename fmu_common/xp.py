"""The array namespaces the units' equations are written against: one case on Python floats
(:data:`MATH`), a batch on numpy arrays (:data:`NUMPY`); :mod:`fmu_common.codegen` adds the tracer's.

Imports numpy only.
"""
from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ArrayNamespace", "MATH", "NUMPY", "py_min", "py_max", "fma"]


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)      # min(max(x, lo), hi), without two calls


def _where(cond, a, b):
    return a if cond else b


def _np_clip(x, lo, hi):
    return np.minimum(np.maximum(x, lo), hi)


def _select(conditions, choices, default, *args):
    i = (*conditions, True).index(True)             # the first true condition (a bool is 0 or 1)
    return (choices[i] if i < len(choices) else default)(*args)


def _take(table, index):
    return table[int(index)]


def _np_select(conditions, choices, default, *args):
    chosen = []                      # a Python bool chooses here, as for one case; arrays choose per entry
    for cond, choice in zip(conditions, choices):
        if cond is True or cond is False:
            if cond:
                default = choice
                break
            continue
        chosen.append((cond, choice))
    out = default(*args)
    for cond, choice in reversed(chosen):
        out = tuple(np.where(cond, c, o) for c, o in zip(choice(*args), out, strict=True))
    return out


def _np_take(table, index):
    return _np_select([index == i for i in range(len(table))], [lambda row=row: row for row in table],
                      lambda: table[-1])


def fma(x: float, y: float, z: float) -> float:
    """``x * y + z`` rounded once (IEEE 754 fusedMultiplyAdd, C's ``fma``): exact rational arithmetic of the
    floats, then the one correctly rounded conversion of CPython's integer division (a non-finite ``x`` or
    ``y``: ``x * y + z``, a non-finite ``z`` with finite ``x, y``: ``z``, which are the fused results there; an
    exact zero: the sum of the product and ``z``, whose sign is IEEE's)."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return x * y + z
    if not math.isfinite(z):
        return z                      # the exact product is finite
    nx, dx = x.as_integer_ratio()
    ny, dy = y.as_integer_ratio()
    nz, dz = z.as_integer_ratio()
    num = nx * ny * dz + nz * dx * dy
    if num == 0:
        return x * y + z              # x * y is exact here: 0, or -z
    try:
        return num / (dx * dy * dz)
    except OverflowError:             # beyond the largest float: rounds to the infinity of its sign
        return math.inf if num > 0 else -math.inf


_np_fma_objects = np.frompyfunc(fma, 3, 1)


def _np_fma(x, y, z):
    return np.asarray(_np_fma_objects(x, y, z), dtype=float)


def py_min(a, b):
    """Python's ``min(a, b)``: ``b`` only where ``b < a`` (a tie or a NaN keeps ``a``), per entry."""
    return np.where(b < a, b, a)


def py_max(a, b):
    """Python's ``max(a, b)``: ``b`` only where ``b > a`` (a tie or a NaN keeps ``a``), per entry."""
    return np.where(b > a, b, a)


@dataclass(frozen=True)
class ArrayNamespace:
    """The few functions the shared equations use (the array-API idea, minimal).

    The equations are written once against a namespace: :data:`MATH` evaluates one case on
    Python floats (bit for bit the scalar arithmetic), :data:`NUMPY` evaluates a batch on arrays
    with one entry per case, and the tracer's namespace (:data:`fmu_common.codegen.TRACE`) records
    them as C. Arithmetic, ``abs``, ``**``, comparisons and ``&``/``|`` on the Booleans work on all
    three as they are; a choice by value goes through :attr:`where`, :attr:`select`, :attr:`clip`,
    :attr:`minimum` or :attr:`maximum`, never through ``if`` (one case's :attr:`select` and :attr:`take` are
    an ``if`` and an index: they return the very objects chosen, and only the chosen choice is evaluated).
    """

    name: str
    sin: Callable
    cos: Callable
    clip: Callable      # clip(x, lo, hi) = lo if x < lo else (hi if x > hi else x)
    where: Callable     # where(cond, a, b)
    sqrt: Callable = math.sqrt
    atan2: Callable = math.atan2
    acos: Callable = math.acos
    expm1: Callable = math.expm1
    hypot: Callable = math.hypot   # numpy's is the C library's, within an ulp of Python's
    minimum: Callable = min     # minimum(a, b): Python's min(a, b)
    maximum: Callable = max     # maximum(a, b): Python's max(a, b)
    floordiv: Callable = operator.floordiv   # floordiv(a, b): Python's a // b of floats
    isinf: Callable = math.isinf
    fma: Callable = fma         # fma(x, y, z): x * y + z rounded once
    # select(conditions, choices, default, *args): choices[i](*args) (a tuple) of the first true conditions[i], else
    # default(*args);
    # one case calls only the chosen callable, a batch and the tracer all of them
    select: Callable = _select
    # take(table, index): the row table[index] of a tuple of tuples, index an integral float in range
    take: Callable = _take


MATH = ArrayNamespace("math", math.sin, math.cos, _clip, _where)
NUMPY = ArrayNamespace("numpy", np.sin, np.cos, _np_clip, np.where, np.sqrt, np.arctan2, np.arccos, np.expm1, np.hypot,
                       py_min, py_max, np.floor_divide, np.isinf, _np_fma, _np_select, _np_take)
