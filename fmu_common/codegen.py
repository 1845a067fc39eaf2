r"""The code generator: the tracer (:class:`Sym`, :class:`Cond`, :class:`Trace`, :data:`TRACE`), the
C writers (:func:`generate`: a CPython extension module; :func:`c_function` and :func:`c_unit`: plain
C), and the one build, cache and load of the generated modules (:func:`load`, :func:`compiled`,
:func:`shipped_files`).

Why the C is Python's to the bit, what may be traced and how the plain C is called: ``docs/codegen.md``.
Imports :mod:`fmu_common.toolchain` and :mod:`fmu_common.xp` only.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import math
import os
import sys
import sysconfig
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .files import atomic_write
from .toolchain import build_library, cached_build, checkout_build_dir, compiler_identity, find_compiler
from .xp import MATH, ArrayNamespace

__all__ = ["Sym", "Cond", "Trace", "TracingError", "KernelBuildError", "CArg", "CFunction", "KernelSource",
           "Loaded", "TRACE", "operand", "outputs", "generate", "c_function", "c_unit", "compile_module", "load",
           "compiled", "shipped_files", "shipped_dirs", "c_signature", "c_header", "STATUS_OK", "STATUS_INPUT",
           "STATUS_OUTPUT",
           "SHIPPED", "CACHE", "FLAGS", "MODEL_CFLAGS", "EXT_SUFFIX", "selection_c", "rule_c", "c_macro",
           "with_fallback"]

SHIPPED = Path(__file__).with_name("compiled")
CACHE = checkout_build_dir("kernel")      # the repository's gitignored build/kernel (None inside an FMU)
# -Wno-unused-variable: Python computes values the outputs never read (the first joint's stage angles)
FLAGS = ("-shared", "-fPIC", "-O2", "-DNDEBUG", "-fno-fast-math", "-ffp-contract=off", "-fno-builtin-sin",
         "-fno-builtin-cos", "-fno-builtin-pow", "-Wall", "-Wno-unused-variable")
# a C FMU's model.c (fmu_common/c/model.h): the kernels' flags (no reassociation, no fused multiply-add, each
# sin/cos/pow a libm call) without an extension module's -shared and its warnings
MODEL_CFLAGS = tuple(f for f in FLAGS if f not in ("-shared", "-Wall", "-Wno-unused-variable")) + ("-fno-builtin-pow",)
EXT_SUFFIX = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
STATUS_OK, STATUS_INPUT, STATUS_OUTPUT = 0, 1, 2     # a plain C function returns: fine, an input, a result not finite
_NAME = "@NAME@"


class TracingError(RuntimeError):
    """The traced Python code did something the straight-line C cannot express (a branch on a value, ...)."""


class KernelBuildError(RuntimeError):
    """Compiling the generated C failed (the message names the command and its error)."""


# ---------------------------------------------------------------------- the tracer
class Trace:
    """The record of one traced evaluation: the C statements, in the order Python evaluated them."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def input(self, ref: str) -> Sym:
        """A traced value read from the C expression ``ref`` (an argument or a loop variable)."""
        return Sym(self, ref)

    def inputs(self, name: str, n: int) -> tuple:
        """The traced values of the C array ``name``'s ``n`` entries."""
        return tuple(Sym(self, f"{name}[{i}]") for i in range(n))

    def flag(self, ref: str) -> Cond:
        """A traced Boolean read from the C expression ``ref`` (a double: true where it is not 0)."""
        return self.cond(f"{ref} != 0.0")

    def emit(self, expr: str) -> Sym:
        """A new SSA value ``vN = expr``."""
        ref = f"v{len(self.lines)}"
        self.lines.append(f"const double {ref} = {expr};")
        return Sym(self, ref)

    def cond(self, expr: str) -> Cond:
        """A new SSA Boolean ``bN = expr`` (an int, 0 or 1)."""
        ref = f"b{len(self.lines)}"
        self.lines.append(f"const int {ref} = {expr};")
        return Cond(self, ref)

    def binary(self, a, op: str, b):
        """``a op b`` with a traced value on one side (``NotImplemented`` for an operand that is no number)."""
        x, y = operand(a), operand(b)
        if x is None or y is None:
            return NotImplemented
        return self.emit(f"{x} {op} {y}")

    def compare(self, a, op: str, b):
        """The traced Boolean ``a op b`` (``NotImplemented`` for an operand that is no number)."""
        x, y = operand(a), operand(b)
        if x is None or y is None:
            return NotImplemented
        return self.cond(f"{x} {op} {y}")

    def call(self, name: str, *args) -> Sym:
        """``name(args)``, a call of the C library's function of that name."""
        refs = [operand(a) for a in args]
        if None in refs:
            raise TracingError(f"{name}() of {args!r}: an argument is no number")
        return self.emit(f"{name}({', '.join(refs)})")


def operand(value) -> str | None:
    """The C text of ``value``: a traced value's name (a traced Boolean as the 1.0 or 0.0 Python's
    arithmetic makes of it), a Python float as its exact hexadecimal literal (an int or a bool as the
    float Python's mixed arithmetic converts it to); None for anything else."""
    if isinstance(value, Sym):
        return value.ref
    if isinstance(value, Cond):
        return value.number().ref
    if type(value) is bool or (type(value) is int and abs(value) <= 2 ** 53):
        value = float(value)
    if type(value) is not float:
        return None
    if not math.isfinite(value):
        raise TracingError(f"the traced code uses the constant {value!r}, which C has no literal for")
    text = value.hex()
    return f"({text})" if text.startswith("-") else text


def _flag(value) -> str | None:
    """The C text of a Boolean: a traced one's name, a Python bool as 1 or 0; None for anything else."""
    if isinstance(value, Cond):
        return value.ref
    if type(value) is bool:
        return str(int(value))
    return None


def _trace_of(*values) -> Trace | None:
    return next((v.trace for v in values if isinstance(v, (Sym, Cond))), None)


def _binary(op: str) -> tuple:
    """``Sym op other`` and ``other op Sym``: each records one C operation, the operands in Python's order."""
    def left(self, other):
        return self.trace.binary(self, op, other)

    def right(self, other):
        return self.trace.binary(other, op, self)
    return left, right


def _compare(op: str):
    def f(self, other):
        return self.trace.compare(self, op, other)
    return f


class Sym:
    """A float of the traced code: arithmetic on it records one C operation and returns the result's name.

    ``+ - * /`` and ``**`` (either side), unary ``-``, ``abs``, ``//`` (Python's floor division of floats,
    :func:`floordiv`) and the comparisons (a :class:`Cond`) are defined; a truth test raises
    :class:`TracingError` (a branch would be taken on a value the trace does not know).
    """

    __slots__ = ("trace", "ref")

    def __init__(self, trace: Trace, ref: str) -> None:
        self.trace, self.ref = trace, ref

    __add__, __radd__ = _binary("+")
    __sub__, __rsub__ = _binary("-")
    __mul__, __rmul__ = _binary("*")
    __truediv__, __rtruediv__ = _binary("/")
    __lt__, __le__, __gt__, __ge__ = _compare("<"), _compare("<="), _compare(">"), _compare(">=")
    __eq__, __ne__ = _compare("=="), _compare("!=")
    __hash__ = None

    def __pow__(self, other):
        return self.trace.call("pow", self, other) if operand(other) is not None else NotImplemented

    def __rpow__(self, other):
        return self.trace.call("pow", other, self) if operand(other) is not None else NotImplemented

    def __floordiv__(self, other):
        return floordiv(self, other) if operand(other) is not None else NotImplemented

    def __rfloordiv__(self, other):
        return floordiv(other, self) if operand(other) is not None else NotImplemented

    def __neg__(self):
        return self.trace.emit(f"-{self.ref}")

    def __abs__(self):
        return self.trace.emit(f"fabs({self.ref})")

    def __bool__(self):
        raise TracingError(f"a truth test on the traced value {self.ref}: the kernel has no branches")


def _logic(op: str) -> tuple:
    def f(self, other):
        x, y = _flag(self), _flag(other)
        if x is None or y is None:
            return NotImplemented
        return self.trace.cond(f"{x} {op} {y}")
    return f, f


def _as_number(name: str) -> Callable:
    def f(self, *other):
        return getattr(self.number(), name)(*other)
    return f


class Cond:
    """A Boolean of the traced code (a comparison of traced values): ``&``, ``|``, ``^`` with another
    Boolean (or a Python bool) and ``~`` (not) record one C operation; in arithmetic it is the 1.0 or
    0.0 Python makes of a bool. A truth test (``if``, ``and``, ``or``, ``not``) raises :class:`TracingError`."""

    __slots__ = ("trace", "ref", "_number")

    def __init__(self, trace: Trace, ref: str) -> None:
        self.trace, self.ref, self._number = trace, ref, None

    __and__, __rand__ = _logic("&")
    __or__, __ror__ = _logic("|")
    __xor__, __rxor__ = _logic("^")
    __hash__ = None

    def __invert__(self):
        return self.trace.cond(f"!{self.ref}")

    def number(self) -> Sym:
        """The traced float 1.0 or 0.0 of this Boolean (recorded once)."""
        if self._number is None:
            self._number = self.trace.emit(f"(double){self.ref}")
        return self._number

    def __bool__(self):
        raise TracingError(f"a truth test on the traced Boolean {self.ref}: the kernel has no branches "
                           "(choose with xp.where)")


for _name in ("__add__", "__radd__", "__sub__", "__rsub__", "__mul__", "__rmul__", "__truediv__", "__rtruediv__",
              "__neg__", "__abs__"):
    setattr(Cond, _name, _as_number(_name))
del _name


def _unary(name: str, python: Callable) -> Callable:
    def f(x):
        if not isinstance(x, (Sym, Cond)):
            return python(x)                     # a constant: evaluated by Python, as untraced
        return x.trace.call(name, x)
    f.__name__ = name
    return f


def _atan2(y, x):
    trace = _trace_of(y, x)
    return math.atan2(y, x) if trace is None else trace.call("atan2", y, x)


def where(cond, a, b):
    """``a`` where ``cond`` else ``b``, as a C ternary; a Python bool chooses here (nothing is recorded).
    Both Booleans: a traced Boolean; else a traced float."""
    if type(cond) is bool:
        return a if cond else b
    if not isinstance(cond, Cond):
        raise TracingError(f"where() chooses on {cond!r}, not a Boolean")
    x, y = _flag(a), _flag(b)
    if x is not None and y is not None:
        return cond.trace.cond(f"{cond.ref} ? {x} : {y}")
    x, y = operand(a), operand(b)
    if x is None or y is None:
        raise TracingError(f"where() of {a!r} and {b!r}: not numbers")
    return cond.trace.emit(f"{cond.ref} ? {x} : {y}")


def clip(x, lo, hi):
    """:data:`fmu_common.xp.MATH`'s clip, ``lo if x < lo else (hi if x > hi else x)``, as selects."""
    if _trace_of(x, lo, hi) is None:
        return MATH.clip(x, lo, hi)
    return where(x < lo, lo, where(x > hi, hi, x))


def minimum(a, b):
    """Python's ``min(a, b)``: ``b if b < a else a`` (a tie or a NaN keeps ``a``)."""
    return min(a, b) if _trace_of(a, b) is None else where(b < a, b, a)


def maximum(a, b):
    """Python's ``max(a, b)``: ``b if b > a else a`` (a tie or a NaN keeps ``a``)."""
    return max(a, b) if _trace_of(a, b) is None else where(b > a, b, a)


def floordiv(x, y):
    """Python's ``x // y`` of floats, CPython's algorithm (``_float_div_mod``) in traced operations: fmod
    (exact), the quotient snapped to the nearest integral value, zeros signed as the true quotient's."""
    trace = _trace_of(x, y)
    if trace is None:
        return x // y
    mod = trace.call("fmod", x, y)
    div = (x - mod) / y
    div = where((mod != 0.0) & ((y < 0.0) ^ (mod < 0.0)), div - 1.0, div)
    low = trace.call("floor", div)
    snapped = where(div - low > 0.5, low + 1.0, low)
    return where(div != 0.0, snapped, trace.call("copysign", 0.0, x / y))


def select(conditions, choices, default, *args):
    """``choices[i](*args)`` (a tuple) of the first true ``conditions[i]``, else ``default(*args)``: every choice
    that a traced Boolean decides is traced, then chosen per entry by selects from the last condition to the
    first; a Python bool chooses here (nothing is recorded for a choice it rules out)."""
    pending = []
    for cond, choice in zip(conditions, choices):
        if type(cond) is bool:
            if cond:
                default = choice
                break
            continue
        if not isinstance(cond, Cond):
            raise TracingError(f"select() chooses on {cond!r}, not a Boolean")
        pending.append((cond, choice))
    out = tuple(default(*args))
    for cond, choice in reversed(pending):
        out = tuple(where(cond, c, o) for c, o in zip(choice(*args), out, strict=True))
    return out


def take(table, index):
    """The row ``table[index]`` of a tuple of tuples (constants or traced values) at a traced integral ``index``."""
    if _trace_of(index) is None:
        return table[int(index)]
    return select([index == float(i) for i in range(len(table) - 1)], [lambda row=row: row for row in table[:-1]],
                  lambda: table[-1])


_T27 = 134217729.0      # 2 ** 27 + 1, Veltkamp's splitting constant


def _split(x) -> tuple:
    t = x * _T27
    hi = t - (t - x)
    return hi, x - hi


def _accumulate(csum, frac, x) -> tuple:
    old = csum
    csum = csum + x
    return csum, frac + ((old - csum) + x)


def hypot(x, y):
    """Python's ``math.hypot(x, y)`` (not the C library's): CPython 3.11's ``vector_norm`` of two
    coordinates (not NaN) in traced operations (lossless power-of-two scaling, Veltkamp-Dekker squares, compensated
    sums and a differential correction; subnormal maxima divided instead), chosen by selects."""
    trace = _trace_of(x, y)
    if trace is None:
        return math.hypot(x, y)
    ax, ay = abs(x), abs(y)
    mx = where(ay > ax, ay, ax)                                  # CPython's max over the |coordinates|
    safe = where(mx == 0.0, 1.0, mx)                             # ilogb(0) is no exponent
    max_e = trace.emit(f"(double)(ilogb({operand(safe)}) + 1)")     # frexp's exponent of mx
    scale = trace.emit(f"ldexp(1.0, -ilogb({operand(safe)}) - 1)")  # ldexp(1.0, -max_e)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    for v in (ax, ay):
        hi, lo = _split(v * scale)
        csum, frac1 = _accumulate(csum, frac1, hi * hi)
        csum, frac2 = _accumulate(csum, frac2, 2.0 * hi * lo)
        frac3 = frac3 + lo * lo
    h = trace.call("sqrt", csum - 1.0 + (frac1 + frac2 + frac3))
    hi, lo = _split(h)
    csum, frac1 = _accumulate(csum, frac1, -hi * hi)
    csum, frac2 = _accumulate(csum, frac2, -2.0 * hi * lo)
    csum, frac3 = _accumulate(csum, frac3, -lo * lo)
    normal = (h + (csum - 1.0 + (frac1 + frac2 + frac3)) / (2.0 * h)) / scale
    csum, frac1 = 1.0, 0.0
    for v in (ax, ay):
        q = v / mx
        csum, frac1 = _accumulate(csum, frac1, q * q)
    tiny = mx * trace.call("sqrt", csum - 1.0 + frac1)
    return where(_isinf(mx) | (mx == 0.0), mx, where(max_e < -1023.0, tiny, normal))


def _fma(x, y, z):
    """C's ``fma(x, y, z)``: ``x * y + z`` rounded once, :func:`fmu_common.xp.fma`'s result."""
    trace = _trace_of(x, y, z)
    return MATH.fma(x, y, z) if trace is None else trace.call("fma", x, y, z)


def _isinf(x):
    return math.isinf(x) if _trace_of(x) is None else x.trace.cond(f"isinf({operand(x)}) != 0")


TRACE = ArrayNamespace("trace", _unary("sin", math.sin), _unary("cos", math.cos), clip, where,
                       _unary("sqrt", math.sqrt), _atan2, _unary("acos", math.acos),
                       _unary("expm1", math.expm1), hypot, minimum, maximum, floordiv,
                       _isinf, _fma, select, take)


# ---------------------------------------------------------------------- the generator
@dataclass(frozen=True)
class CArg:
    """One argument of a compiled function, a C variable of its ``name``: ``size`` floats (any sequence,
    a C array), one float (``size == 0``, a ``double``) or, with ``count``, an int >= 1 (a ``long``).

    A float must be a Python ``float`` (a subclass too), except in a sequence with ``ints``, where
    an ``int`` is converted as Python's mixed arithmetic converts it; anything else is refused with
    a ``TypeError`` (the caller then evaluates in Python).
    """

    name: str
    size: int = 0
    ints: bool = False
    count: bool = False


@dataclass(frozen=True)
class CFunction:
    """A traced function as C: its ``name``, its one-line ``doc``, its arguments ``params`` and its
    ``body``, C statements that read the arguments by name and set ``out[0 ..]`` (its last lines); the
    result is one tuple of ``shape`` floats (an int) or a tuple of tuples of these sizes (a tuple of ints).

    For the plain C (:func:`c_function`): ``layout`` names the parts of ``out`` (name and size, in order),
    ``status`` the traced Booleans that make it return an error code instead (``(ref, code, meaning)``,
    tested in order, codes > :data:`STATUS_OUTPUT`), and ``finite`` whether a non-finite input or
    result is an error too (:data:`STATUS_INPUT`, :data:`STATUS_OUTPUT`).
    """

    name: str
    doc: str
    params: tuple[CArg, ...]
    body: tuple[str, ...]
    shape: int | tuple[int, ...]
    layout: tuple[tuple[str, int], ...] = ()
    status: tuple[tuple[str, int, str], ...] = ()
    finite: bool = True

    @property
    def n_out(self) -> int:
        return self.shape if isinstance(self.shape, int) else sum(self.shape)


@dataclass(frozen=True)
class KernelSource:
    """The generated C of one module: its ``name`` (a prefix and a digest of ``text``), the name of its
    one ``function`` and the source ``text``."""

    name: str
    function: str
    text: str


def outputs(trace: Trace, values) -> tuple[list[str], int | tuple[int, ...]]:
    """The body of a straight-line function: ``trace``'s lines and those that set ``out[..]`` from its
    result ``values`` (numbers or traced Booleans, or tuples of them), and the result's shape."""
    nested = any(isinstance(v, tuple) for v in values)
    refs = [[operand(v) for v in part] if isinstance(part, tuple) else [None] for part in values] if nested \
        else [[operand(v) for v in values]]
    if any(None in part for part in refs):
        raise TracingError(f"the traced code returned {values!r}, not numbers or tuples of numbers")
    flat = [r for part in refs for r in part]
    shape = tuple(map(len, refs)) if nested else len(flat)
    return trace.lines + [f"out[{i}] = {r};" for i, r in enumerate(flat)], shape


_NESTED = r"""/* `parts` tuples of the sizes in `sizes`, the floats of v in order */
static PyObject *nested(const double *v, const Py_ssize_t *sizes, Py_ssize_t parts)
{
    PyObject *out = PyTuple_New(parts);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t p = 0; p < parts; v += sizes[p++]) {
        PyObject *t = floats(v, sizes[p]);
        if (t == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, p, t);
    }
    return out;
}

"""

_MODULE = r"""/* Generated by fmu_common/codegen.py from @FROM@: each line of @FN@'s body is one floating-point
 * operation of the Python code, in Python's order. Do not edit; compile with @FLAGS@. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* a float, or (ints) an int as Python's mixed arithmetic converts it */
static int number(PyObject *o, double *out, const char *what, int ints)
{
    if (PyFloat_Check(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    if (ints && PyLong_Check(o)) {
        *out = PyLong_AsDouble(o);
        return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
    }
    PyErr_Format(PyExc_TypeError, "%s: expected a float, got %.200s", what, Py_TYPE(o)->tp_name);
    return -1;
}

static int numbers(PyObject *arg, double *out, Py_ssize_t n, const char *what, int ints)
{
    PyObject *seq = PySequence_Fast(arg, what);
    if (seq == NULL)
        return -1;
    if (PySequence_Fast_GET_SIZE(seq) != n) {
        PyErr_Format(PyExc_ValueError, "%s must have %zd entries, got %zd", what, n, PySequence_Fast_GET_SIZE(seq));
        Py_DECREF(seq);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < n; ++i) {
        if (number(items[i], &out[i], what, ints) < 0) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    return 0;
}

static inline int count(PyObject *arg, long *out, const char *what)
{
    *out = PyLong_AsLong(arg);
    if (*out == -1 && PyErr_Occurred())
        return -1;
    if (*out < 1) {
        PyErr_Format(PyExc_ValueError, "%s must be >= 1, got %ld", what, *out);
        return -1;
    }
    return 0;
}

static int all_finite(const double *v, Py_ssize_t n)
{
    for (Py_ssize_t i = 0; i < n; ++i) {
        if (!isfinite(v[i]))
            return 0;
    }
    return 1;
}

static PyObject *floats(const double *v, Py_ssize_t n)
{
    PyObject *out = PyTuple_New(n);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *f = PyFloat_FromDouble(v[i]);
        if (f == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, i, f);
    }
    return out;
}

@NESTED@static PyObject *@FN@(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
@DECLARE@
    double out[@NOUT@];
    (void)module;
    if (nargs != @NARGS@) {
        PyErr_Format(PyExc_TypeError, "@SIGNATURE@ takes @NARGS@ arguments, got %zd", nargs);
        return NULL;
    }
@PARSE@
    if (!(@FINITE@))
        Py_RETURN_NONE;        /* a non-finite input: Python decides */
    {
@BODY@
    }
    if (!all_finite(out, @NOUT@))
        Py_RETURN_NONE;        /* a non-finite result (where Python may raise): Python decides */
    return @RESULT@;
}

static PyMethodDef methods[] = {
    {"@FN@", (PyCFunction)(void (*)(void))@FN@, METH_FASTCALL, "@SIGNATURE@ -> @DOC@"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "@NAME@", "@FN@, generated by fmu_common/codegen.py from @FROM@", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit_@NAME@(void)
{
    return PyModule_Create(&module_def);
}
"""


def _indent(lines, depth: int) -> str:
    return "\n".join(" " * (4 * depth) + line for line in lines)


def _c_arg(p: CArg, i: int) -> tuple[str, str, str]:
    """The declaration, the parsing and the finiteness test of argument ``i``, ``p``."""
    if p.count:
        return f"long {p.name};", f"if (count(args[{i}], &{p.name}, \"{p.name}\") < 0)", ""
    if p.size:
        return (f"double {p.name}[{p.size}];",
                f"if (numbers(args[{i}], {p.name}, {p.size}, \"{p.name}\", {int(p.ints)}) < 0)",
                f"all_finite({p.name}, {p.size})")
    return f"double {p.name};", f"if (number(args[{i}], &{p.name}, \"{p.name}\", 0) < 0)", f"all_finite(&{p.name}, 1)"


def generate(function: CFunction, prefix: str, origin: str) -> KernelSource:
    """The extension module of ``function`` (generated from the Python code named in ``origin``), named
    ``prefix`` and a digest of its source."""
    declare, parse, tests = zip(*(_c_arg(p, i) for i, p in enumerate(function.params)))
    signature = f"{function.name}({', '.join(p.name for p in function.params)})"
    nested = ""
    if isinstance(function.shape, int):
        result = f"floats(out, {function.shape})"
    else:
        nested = _NESTED
        sizes = ", ".join(map(str, function.shape))
        declare += (f"static const Py_ssize_t sizes[{len(function.shape)}] = {{{sizes}}};",)
        result = f"nested(out, sizes, {len(function.shape)})"
    replacements = {"@FROM@": origin, "@FN@": function.name, "@FLAGS@": " ".join(FLAGS), "@DOC@": function.doc,
                    "@SIGNATURE@": signature, "@NARGS@": str(len(function.params)),
                    "@NOUT@": str(function.n_out), "@DECLARE@": _indent(declare, 1),
                    "@PARSE@": "\n".join(f"    {line}\n        return NULL;" for line in parse),
                    "@FINITE@": " && ".join(t for t in tests if t), "@BODY@": _indent(function.body, 2),
                    "@RESULT@": result, "@NESTED@": nested}
    text = _MODULE
    for key, value in replacements.items():
        text = text.replace(key, value)
    name = prefix + hashlib.sha256(text.encode()).hexdigest()[:16]
    return KernelSource(name, function.name, text.replace(_NAME, name))


# ---------------------------------------------------------------------- plain C
def _c_declaration(p: CArg) -> str:
    if p.count:
        return f"long {p.name}"
    return f"const double *{p.name}" if p.size else f"double {p.name}"


def c_signature(function: CFunction, name: str | None = None) -> str:
    """The C prototype of :func:`c_function`'s function (without ``static`` and ``;``)."""
    args = ", ".join((*map(_c_declaration, function.params), "double *out"))
    return f"int {name or function.name}({args})"


def _layout(function: CFunction) -> str:
    parts, at = [], 0
    layout = function.layout or ((("out", function.n_out),) if isinstance(function.shape, int)
                                 else tuple((f"part{i}", n) for i, n in enumerate(function.shape)))
    for part, n in layout:
        parts.append(f"{part} = out[{at}]" if n == 1 else f"{part} = out[{at}..{at + n - 1}]")
        at += n
    if at != function.n_out:
        raise TracingError(f"{function.name}: the layout {layout!r} has {at} entries, the result {function.n_out}")
    return ", ".join(parts)


def c_function(function: CFunction, *, name: str | None = None, static: bool = False) -> str:
    """``function`` as a plain C function (no Python), from the same traced body as :func:`generate`'s.

    ``int name(<params>, double *out)``: an array parameter is a ``const double *`` of its size, a
    float a ``double``, a count a ``long``; the results go to ``out`` (:attr:`CFunction.layout`). It
    returns :data:`STATUS_OK` (0) with ``out`` written, or, leaving ``out`` untouched, the code of the
    first error: :data:`STATUS_INPUT` (an input is not finite), a traced status (:attr:`CFunction.status`),
    :data:`STATUS_OUTPUT` (a result is not finite), those two where :attr:`CFunction.finite`.
    """
    body = list(function.body)
    first_out = len(body)
    while first_out > 0 and body[first_out - 1].startswith("out["):
        first_out -= 1
    results = [line.replace("out[", "res[", 1) for line in body[first_out:]]
    lines = []
    if function.finite:
        tests = [f"!codegen_finite({p.name}, {p.size})" if p.size else f"!isfinite({p.name})"
                 for p in function.params if not p.count]
        if tests:
            lines.append(f"if ({' || '.join(tests)})")
            lines.append(f"    return {STATUS_INPUT};")
    lines += body[:first_out]
    for ref, code, _ in function.status:
        lines.append(f"if ({ref})")
        lines.append(f"    return {code};")
    lines.append(f"double res[{function.n_out}];")
    lines += results
    if function.finite:
        lines.append(f"if (!codegen_finite(res, {function.n_out}))")
        lines.append(f"    return {STATUS_OUTPUT};")
    lines.append(f"for (int i = 0; i < {function.n_out}; ++i)")
    lines.append("    out[i] = res[i];")
    lines.append(f"return {STATUS_OK};")
    errors = [f"{STATUS_INPUT} an input not finite"] if function.finite else []
    errors += [f"{code} {meaning}" for _, code, meaning in function.status]
    errors += [f"{STATUS_OUTPUT} a result not finite"] if function.finite else []
    doc = (f"/* {name or function.name}: {function.doc}\n"
           f" * out: {_layout(function)}\n"
           f" * returns 0 (out written){''.join(f'; {e}' for e in errors)} (out untouched) */\n")
    return (doc + ("static " if static else "") + c_signature(function, name) + "\n{\n" + _indent(lines, 1)
            + "\n}\n")


_UNIT = """/* Generated by fmu_common/codegen.py from @FROM@: each line of a function's body is one
 * floating-point operation of the Python code, in Python's order, so that the results are Python's
 * to the bit. Do not edit; compile with @FLAGS@. */
#include <math.h>

#ifndef CODEGEN_FINITE_DEFINED
#define CODEGEN_FINITE_DEFINED
static inline int codegen_finite(const double *v, long n)
{
    for (long i = 0; i < n; ++i) {
        if (!isfinite(v[i]))
            return 0;
    }
    return 1;
}
#endif

"""


def c_header(functions: Sequence[CFunction], guard: str, *, prefix: str = "") -> str:
    """The prototypes of :func:`c_unit`'s functions (not ``static``), with their comments, as a header
    guarded by ``guard``."""
    decls = []
    for f in functions:
        doc = c_function(f, name=prefix + f.name).split(c_signature(f, prefix + f.name))[0]
        decls.append(doc + c_signature(f, prefix + f.name) + ";\n")
    return (f"/* Generated by fmu_common/codegen.py; do not edit. */\n#ifndef {guard}\n#define {guard}\n\n"
            + "\n".join(decls) + "\n#endif\n")


def c_unit(functions: Sequence[CFunction], origin: str, *, prefix: str = "", static: bool = False) -> str:
    """A plain C translation unit of ``functions`` (:func:`c_function`, each named ``prefix`` + its name),
    generated from the Python code named in ``origin``; it includes ``<math.h>`` only and links with ``-lm``."""
    text = _UNIT.replace("@FROM@", origin).replace("@FLAGS@", " ".join(f for f in FLAGS if f not in
                                                                         ("-shared", "-fPIC")))
    return text + "\n".join(c_function(f, name=prefix + f.name, static=static) for f in functions)


# ---------------------------------------------------------------------- building and loading
@dataclass(frozen=True)
class Loaded:
    """What :func:`load` found: the compiled ``function`` (None if there is none) and where it came from, or why not."""

    function: Callable | None
    origin: str


def with_fallback(compiled: Callable | None, python: Callable, convert: Callable | None = None) -> Callable:
    """The one fallback of the compiled paths, built once: a function of the arguments of ``compiled`` (a compiled
    function of :func:`load`) that returns its result where it gives one, else ``python``'s of the same
    arguments, the Python code the function was traced from, which decides (its result or its error).

    ``compiled`` gives none where it refuses: it raises ``TypeError``, ``ValueError`` or ``OverflowError`` (an
    argument that is not a float, a sequence of another size, an int too large), or returns None (an input or a
    result that is not finite); any other error propagates. Where ``compiled`` is None (there is none), the
    function is ``python`` itself. ``convert`` (None: the result as it is) makes a compiled result what ``python``
    returns, ``convert(result, args)`` with ``args`` the tuple of the arguments, outside the refusal test."""
    if compiled is None:
        return python

    def call(*args):
        try:
            result = compiled(*args)
        except (TypeError, ValueError, OverflowError):
            result = None
        if result is None:
            return python(*args)                 # outside the except: Python's error is its own, not a consequence
        return result if convert is None else convert(result, args)
    return call


class CompiledFunction:
    """A core's attribute that holds its compiled function (None: there is none). Setting it also sets the core's
    attribute ``call``, the function the core calls: :func:`with_fallback` of the compiled function and the core's
    method named ``python`` (with its method ``convert``, if named). Reading it gives the compiled function."""

    def __init__(self, call: str, python: str, convert: str | None = None, doc: str | None = None) -> None:
        self.call, self.python, self.convert, self.__doc__ = call, python, convert, doc

    def __set_name__(self, owner, name: str) -> None:
        self.private = f"_{name}"

    def __get__(self, core, owner=None):
        return self if core is None else getattr(core, self.private)

    def __set__(self, core, function: Callable | None) -> None:
        setattr(core, self.private, function)
        convert = getattr(core, self.convert) if self.convert else None
        setattr(core, self.call, with_fallback(function, getattr(core, self.python), convert))


def compile_module(source: KernelSource, target: Path, compiler) -> Path:
    """Compile ``source`` with ``compiler`` (a command, :func:`fmu_common.toolchain.find_compiler`) and
    :data:`FLAGS` into the extension module file ``target``, atomically; the C source lands beside it."""
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise KernelBuildError(f"no Python.h in {include} (the Python development headers are missing)")
    src = atomic_write(target.parent / f"{source.name}.c", lambda tmp: tmp.write_text(source.text))
    return build_library(compiler, (*FLAGS, f"-I{include}"), [src], target, KernelBuildError, libs=("-lm",))


def _import(source: KernelSource, path: Path) -> Loaded:
    try:
        loader = importlib.machinery.ExtensionFileLoader(source.name, str(path))
        spec = importlib.util.spec_from_file_location(source.name, path, loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
        return Loaded(getattr(module, source.function), str(path))
    except (ImportError, OSError, AttributeError, SystemError) as exc:
        return Loaded(None, f"{path} did not load: {exc}")


def shipped_dirs() -> tuple[Path, ...]:
    """The directories that may hold shipped modules.

    Returns
    -------
    tuple of Path
        :data:`SHIPPED`, then ``fmu_common/compiled`` under each ``sys.path`` entry (an FMU's
        ``resources``), in that order, those that are directories; an entry that is not a string,
        or whose directory cannot be examined (too long a name, no permission), is skipped, as
        Python's import skips it.
    """
    found = []
    entries = [p for p in sys.path if isinstance(p, str) and p]
    for d in (SHIPPED, *(Path(p) / SHIPPED.parent.name / SHIPPED.name for p in entries)):
        if d not in found and os.path.isdir(d):        # False, not an error, where it cannot be examined
            found.append(d)
    return tuple(found)


def load(source: Callable[..., KernelSource], *args, shipped: Path | Sequence[Path] | None = SHIPPED,
         cache: Path | None = CACHE, compiler=None) -> Loaded:
    """The compiled function of the module ``source(*args)`` generates (e.g.
    :func:`fmu_plant.kernel.rk4_source`): from the first directory of ``shipped`` (one or several) that
    has it (``<name><EXT_SUFFIX>``), else from ``cache``, compiled there first with ``compiler`` if it is
    missing (no compiling without both). Never raises: when there is no function, :attr:`Loaded.origin`
    says why."""
    try:
        generated = source(*args)
    except TracingError as exc:
        return Loaded(None, str(exc))
    function = generated.function
    dirs = () if shipped is None else (shipped,) if isinstance(shipped, Path) else tuple(shipped)
    for d in dirs:
        if (d / f"{generated.name}{EXT_SUFFIX}").is_file():
            return _import(generated, d / f"{generated.name}{EXT_SUFFIX}")
    shipped = ", ".join(map(str, dirs)) or None
    if cache is None or compiler is None:
        why = "no C compiler" if cache is not None else "no build cache (not run from the repository)"
        return Loaded(None, f"no compiled {function} {generated.name} in {shipped} and {why}")
    try:
        key = "\n".join((generated.text, compiler_identity(compiler), sys.version, EXT_SUFFIX))
    except OSError as exc:
        return Loaded(None, f"{function} did not build: {exc}")
    loaded, problems = cached_build([cache], generated.name, key, EXT_SUFFIX,
                                    lambda target: compile_module(generated, target, compiler),
                                    lambda target: _import(generated, target), (KernelBuildError,))
    return loaded if loaded is not None else Loaded(None, f"{function} did not build: {'; '.join(problems)}")


def compiled(source: Callable[..., KernelSource], *args) -> Loaded:
    """This process's compiled function of ``source(*args)``: shipped (:func:`shipped_dirs`), cached, or
    compiled into the cache with :func:`fmu_common.toolchain.find_compiler`'s compiler (:func:`load`).

    A function found is kept for the process; where none was found, it is looked for again once the
    shipped directories differ: an FMU loaded later (its resources on ``sys.path``) may ship what the
    first did not."""
    found = _FOUND.get((source, args))
    return found if found is not None else _search(source, args, shipped_dirs())


_FOUND: dict[tuple, Loaded] = {}       # (source, args) -> the compiled function found in this process


@functools.cache
def _search(source: Callable[..., KernelSource], args: tuple, dirs: tuple) -> Loaded:
    loaded = load(source, *args, shipped=dirs, compiler=find_compiler() if CACHE is not None else None)
    if loaded.function is not None:
        _FOUND[source, args] = loaded
    return loaded


def shipped_files(sources, compiler) -> dict[str, bytes]:
    """The modules that ``sources`` (callables without arguments returning a :class:`KernelSource`)
    generate, built with ``compiler``, for an FMU's ``resources/``, by path
    (``fmu_common/compiled/<name><EXT_SUFFIX>``); raises :class:`KernelBuildError` (also when a source
    does not trace)."""
    files = {}
    with tempfile.TemporaryDirectory(prefix="kernel_") as d:
        for make in sources:
            try:
                source = make()
            except TracingError as exc:
                raise KernelBuildError(str(exc)) from exc
            lib = compile_module(source, Path(d) / f"{source.name}{EXT_SUFFIX}", compiler)
            files[f"{SHIPPED.parent.name}/{SHIPPED.name}/{lib.name}"] = lib.read_bytes()
    return files


def rule_c(rule, refs: Sequence[str], prefix: str = "") -> str:
    """C statements, in a block of their own, that refuse where ``rule`` (:class:`fmu_common.rules.Rule`) is
    broken: its condition traced over the C expressions ``refs`` of its values, then its message
    (``snprintf(why, size, ...)``, the parameters' names after ``prefix``) and ``return 1``."""
    trace = Trace()
    broken = _flag(rule.violated(TRACE, *(trace.input(r) for r in refs)))
    if broken is None:
        raise TracingError(f"rule on {rule.names}: its condition is not a Boolean")
    fmt, order = rule.printf(prefix)
    text = fmt.replace("\\", "\\\\").replace('"', '\\"')
    lines = [*trace.lines, f"if ({broken}) {{",
             f'    snprintf(why, size, "{text}"{"".join(", " + refs[i] for i in order)});', "    return 1;", "}"]
    return "    {\n" + _indent(lines, 2) + "\n    }"


def c_macro(name: str) -> str:
    """The C macro name part of the FMI variable ``name`` in a model.c: upper case, ``[i]`` as ``_i``, ``.`` as
    ``_`` (``nominal.I2[1]``: ``NOMINAL_I2_1``)."""
    return name.upper().replace("[", "_").replace("]", "").replace(".", "_")


def selection_c(expr: str, name: str, choices, target: str) -> str:
    """C that sets ``int target`` to the 0-based position of the FMI Integer selection ``expr`` (``1 .. n``,
    :class:`fmu_common.params.Param` ``choices``), or refuses with the Python core's reason."""
    legend = ", ".join(f"{i} ({c})" for i, c in enumerate(choices, start=1))
    return (f"    {target} = (int){expr} - 1;\n"
            f"    if ({target} < 0 || {target} >= {len(choices)}) {{\n"
            f"        snprintf(why, size, \"{name} must be one of {legend}, got %d\", (int){expr});\n"
            f"        return 1;\n    }}")
