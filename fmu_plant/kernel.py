r"""The plant's RK4 step as compiled code, generated from the one Python definition.

No equation is written here. :func:`generate` runs the real :func:`fmu_plant.plant.rk4_sizes`,
:func:`fmu_plant.plant.rk4_substep` and :meth:`fmu_plant.arm.ArmEquations.joint_acceleration`
on tracer values (:class:`Sym`) that record each floating-point operation when Python
evaluates it, and writes the record out as straight-line C in SSA form: one ``const double``
per operation, in Python's order, Python's float constants as exact hexadecimal literals
(:meth:`float.hex`), ``sin``/``cos`` as calls of the C library's. The inputs are the state, the
torque, ``dt``, the number of sub-steps and the model's packed coefficients ``inertial`` and
``friction``, so one compiled module serves every parameter set; the loop over the sub-steps
is the only hand-written control flow.

Bit identity with the Python path: every ``+ - * /`` of a Python float is one IEEE 754 binary64
operation, correctly rounded, and so is each line of the C; it is compiled with ``-O2
-fno-fast-math -ffp-contract=off`` (no reassociation, no fused multiply-add) and
``-fno-builtin-sin -fno-builtin-cos`` (gcc would otherwise merge a ``sin`` and a ``cos`` of
one angle into one ``sincos`` call), so each ``sin``/``cos`` is a call of the same libm function
that :func:`math.sin`/:func:`math.cos` call in this process. Where Python would raise
(``math.sin(inf)``, a division by zero), the C result is not finite; the plant then repeats the
step in Python (:meth:`fmu_plant.plant.ArmPlantCore.step`), which decides.

The module is a CPython extension with one ``METH_FASTCALL`` function,
``rk4_step(x, tau, dt, substeps, inertial, friction) -> 6-tuple``. It is found, in order, in
``compiled/`` beside this file (where ``cosim/build.py`` puts it inside the ArmPlant FMU, see
:func:`shipped_files`) and, when running from the repository, in the cache ``build/kernel/``,
where it is compiled on first use with the compiler of :mod:`fmu_common.toolchain`. The
module's name carries a digest of its generated source; the cached file's name also one of the
compiler and the Python version. Nothing here raises for a missing compiler, a failed build or
a file that does not load: :func:`load` then returns no step and says why, and the plant uses
the Python path.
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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fmu_common.toolchain import find_compiler, run

from .arm import ArmModel, ArrayNamespace
from .plant import rk4_sizes, rk4_substep

__all__ = ["Sym", "Trace", "TracingError", "KernelBuildError", "KernelSource", "Loaded", "TRACE", "operand",
           "generate", "compile_module", "cache_path", "load", "compiled_step", "shipped_files",
           "SHIPPED", "CACHE", "FLAGS", "EXT_SUFFIX"]

SHIPPED = Path(__file__).with_name("compiled")


def _repository_cache() -> Path | None:
    """The repository's gitignored ``build/kernel``, when running from the repository (not from an FMU)."""
    root = Path(__file__).resolve().parents[1]
    try:
        return root / "build" / "kernel" if (root / "pyproject.toml").is_file() else None
    except OSError:                  # an unreadable directory: as if not in the repository
        return None


CACHE = _repository_cache()
# -Wno-unused-variable: Python computes the first joint's stage angles, which the dynamics never read (q1 is cyclic)
FLAGS = ("-shared", "-fPIC", "-O2", "-DNDEBUG", "-fno-fast-math", "-ffp-contract=off", "-fno-builtin-sin",
         "-fno-builtin-cos", "-Wall", "-Wno-unused-variable")
EXT_SUFFIX = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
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

    def emit(self, expr: str) -> Sym:
        """A new SSA value ``vN = expr``."""
        ref = f"v{len(self.lines)}"
        self.lines.append(f"const double {ref} = {expr};")
        return Sym(self, ref)

    def binary(self, a, op: str, b):
        """``a op b`` with a traced value on one side (``NotImplemented`` for an operand that is no number)."""
        x, y = operand(a), operand(b)
        if x is None or y is None:
            return NotImplemented
        return self.emit(f"{x} {op} {y}")


def operand(value) -> str | None:
    """The C text of ``value``: a traced value's name, a Python float as its exact hexadecimal literal
    (an int as the float Python's mixed arithmetic converts it to); None for anything else."""
    if isinstance(value, Sym):
        return value.ref
    if type(value) is int and abs(value) <= 2 ** 53:
        value = float(value)
    if type(value) is not float:
        return None
    if not math.isfinite(value):
        raise TracingError(f"the traced code uses the constant {value!r}, which C has no literal for")
    text = value.hex()
    return f"({text})" if text.startswith("-") else text


def _binary(op: str) -> tuple:
    """``Sym op other`` and ``other op Sym``: each records one C operation, the operands in Python's order."""
    def left(self, other):
        return self.trace.binary(self, op, other)

    def right(self, other):
        return self.trace.binary(other, op, self)
    return left, right


class Sym:
    """A float of the traced code: arithmetic on it records one C operation and returns the result's name.

    Only ``+ - * /`` (either side) and unary ``-`` are defined; a comparison or a truth test raises
    :class:`TracingError` (a branch would be taken on a value the trace does not know).
    """

    __slots__ = ("trace", "ref")

    def __init__(self, trace: Trace, ref: str) -> None:
        self.trace, self.ref = trace, ref

    __add__, __radd__ = _binary("+")
    __sub__, __rsub__ = _binary("-")
    __mul__, __rmul__ = _binary("*")
    __truediv__, __rtruediv__ = _binary("/")

    def __neg__(self):
        return self.trace.emit(f"-{self.ref}")

    def __bool__(self):
        raise TracingError(f"a truth test on the traced value {self.ref}: the kernel has no branches")

    def __eq__(self, other):
        raise TracingError(f"a comparison of the traced value {self.ref}: the kernel has no branches")

    __ne__ = __eq__
    __hash__ = None


def _traced(name: str) -> Callable:
    def f(x):
        if not isinstance(x, Sym):
            return getattr(math, name)(x)            # a constant: evaluated by Python, as untraced
        return x.trace.emit(f"{name}({x.ref})")
    f.__name__ = name
    return f


def _branch(*_):
    raise TracingError("clip and where choose by value: the kernel has no branches")


TRACE = ArrayNamespace("trace", _traced("sin"), _traced("cos"), _branch, _branch)


# ---------------------------------------------------------------------- the generator
@dataclass(frozen=True)
class KernelSource:
    """The generated C of one kernel: its module ``name`` (``_arm_rk4_`` and a digest of ``text``)
    and the source ``text``."""

    name: str
    text: str


_TEMPLATE = r"""/* Generated by fmu_plant/kernel.py from fmu_plant.plant.rk4_sizes, fmu_plant.plant.rk4_substep
 * and @MODEL@.joint_acceleration: each line is one floating-point operation of the Python code,
 * in Python's order. Do not edit; compile with @FLAGS@. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define N_INERTIAL @NC@

static void rk4(double *x, const double *t, const double dt, const long n, const double *c, const double *f)
{
    const double nd = (double)n;
@SIZES@
    double s0 = x[0], s1 = x[1], s2 = x[2], s3 = x[3], s4 = x[4], s5 = x[5];
    for (long i = 0; i < n; ++i) {
@SUBSTEP@
    }
    x[0] = s0; x[1] = s1; x[2] = s2; x[3] = s3; x[4] = s4; x[5] = s5;
}

/* a float, or an int as Python's mixed arithmetic converts it (exact_float: floats only) */
static int number(PyObject *o, double *out, const char *what, int exact_float)
{
    if (PyFloat_Check(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    if (!exact_float && PyLong_Check(o)) {
        *out = PyLong_AsDouble(o);
        return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
    }
    PyErr_Format(PyExc_TypeError, "%s: expected a float, got %.200s", what, Py_TYPE(o)->tp_name);
    return -1;
}

static int numbers(PyObject *arg, double *out, Py_ssize_t n, const char *what)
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
        if (number(items[i], &out[i], what, 0) < 0) {
            Py_DECREF(seq);
            return -1;
        }
    }
    Py_DECREF(seq);
    return 0;
}

static PyObject *rk4_step(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    double x[6], t[3], dt, c[N_INERTIAL], f[3];
    (void)module;
    if (nargs != 6) {
        PyErr_Format(PyExc_TypeError, "rk4_step(x, tau, dt, substeps, inertial, friction) takes 6 arguments, "
                     "got %zd", nargs);
        return NULL;
    }
    if (numbers(args[0], x, 6, "x") < 0 || numbers(args[1], t, 3, "tau") < 0 || number(args[2], &dt, "dt", 1) < 0)
        return NULL;
    const long n = PyLong_AsLong(args[3]);
    if (n == -1 && PyErr_Occurred())
        return NULL;
    if (n < 1) {
        PyErr_Format(PyExc_ValueError, "substeps must be >= 1, got %ld", n);
        return NULL;
    }
    if (numbers(args[4], c, N_INERTIAL, "inertial") < 0 || numbers(args[5], f, 3, "friction") < 0)
        return NULL;
    rk4(x, t, dt, n, c, f);
    PyObject *out = PyTuple_New(6);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < 6; ++i) {
        PyObject *v = PyFloat_FromDouble(x[i]);
        if (v == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyTuple_SET_ITEM(out, i, v);
    }
    return out;
}

static PyMethodDef methods[] = {
    {"rk4_step", (PyCFunction)(void (*)(void))rk4_step, METH_FASTCALL,
     "rk4_step(x, tau, dt, substeps, inertial, friction) -> the state after dt (fmu_plant.plant.rk4_step)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "@NAME@", "The arm's RK4 step, generated by fmu_plant/kernel.py", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit_@NAME@(void)
{
    return PyModule_Create(&module_def);
}
"""


def _indent(lines, depth: int) -> str:
    return "\n".join(" " * (4 * depth) + line for line in lines)


def generate(model: type = ArmModel) -> KernelSource:
    """Trace one RK4 step of ``model``'s dynamics (:class:`~fmu_plant.arm.ArmModel` or a subclass) into C.

    The model is not constructed: a bare instance gets traced ``inertial`` (as many entries as
    ``ArmModel().inertial``), ``friction`` and the trig of :data:`TRACE`, so its
    ``joint_acceleration`` runs on tracer values throughout. Raises :class:`TracingError` if the
    code does something the trace cannot record.
    """
    n_inertial = len(ArmModel().inertial)
    trace = Trace()
    try:
        steps = rk4_sizes(trace.input("dt"), trace.input("nd"))     # once, before the loop
        n_sizes = len(trace.lines)
        traced = object.__new__(model)
        traced.inertial = tuple(trace.input(f"c[{i}]") for i in range(n_inertial))
        traced.friction = tuple(trace.input(f"f[{i}]") for i in range(3))
        traced.xp = TRACE
        traced.trig = (TRACE.sin, TRACE.cos)
        state = tuple(trace.input(f"s{i}") for i in range(6))
        tau = tuple(trace.input(f"t[{i}]") for i in range(3))
        out = rk4_substep(traced.joint_acceleration, state, tau, *steps)
    except (TypeError, AttributeError, ValueError) as exc:
        raise TracingError(f"tracing {model.__name__}'s RK4 step failed: {exc}") from exc
    refs = [operand(v) for v in out]
    if len(refs) != 6 or None in refs:
        raise TracingError(f"the traced sub-step returned {out!r}, not 6 numbers")
    substep_c = trace.lines[n_sizes:] + [f"const double o{i} = {r};" for i, r in enumerate(refs)]
    substep_c += [f"s{i} = o{i};" for i in range(6)]
    text = (_TEMPLATE.replace("@MODEL@", f"{model.__module__}.{model.__qualname__}")
            .replace("@FLAGS@", " ".join(FLAGS)).replace("@NC@", str(n_inertial))
            .replace("@SIZES@", _indent(trace.lines[:n_sizes], 1)).replace("@SUBSTEP@", _indent(substep_c, 2)))
    name = "_arm_rk4_" + hashlib.sha256(text.encode()).hexdigest()[:16]
    return KernelSource(name, text.replace(_NAME, name))


# ---------------------------------------------------------------------- building and loading
@dataclass(frozen=True)
class Loaded:
    """What :func:`load` found: the compiled ``step`` (None if there is none) and where it came from, or why not."""

    step: Callable | None
    origin: str


def compile_module(source: KernelSource, target: Path, compiler) -> Path:
    """Compile ``source`` with ``compiler`` (a command, :func:`fmu_common.toolchain.find_compiler`) and
    :data:`FLAGS` into the extension module file ``target``, atomically; the C source lands beside it."""
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise KernelBuildError(f"no Python.h in {include} (the Python development headers are missing)")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="kernel_", dir=target.parent) as d:
        src, lib = Path(d) / f"{source.name}.c", Path(d) / target.name
        src.write_text(source.text)
        run([*compiler, *FLAGS, f"-I{include}", "-o", lib, src, "-lm"], KernelBuildError)
        os.replace(src, target.parent / src.name)
        os.replace(lib, target)
    return target


def cache_path(source: KernelSource, cache: Path, compiler) -> Path:
    """Where the module of ``source`` built by ``compiler`` for this Python lives in ``cache``: its name
    carries a digest of the source, the compiler (command, size and time of its program) and the Python version."""
    st = os.stat(compiler[0])
    key = "\n".join((source.text, *compiler, str(st.st_size), str(st.st_mtime_ns), sys.version, EXT_SUFFIX))
    return cache / f"{source.name}-{hashlib.sha256(key.encode()).hexdigest()[:12]}{EXT_SUFFIX}"


def _import(name: str, path: Path) -> Loaded:
    try:
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        spec = importlib.util.spec_from_file_location(name, path, loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
        return Loaded(module.rk4_step, str(path))
    except (ImportError, OSError, AttributeError, SystemError) as exc:
        return Loaded(None, f"{path} did not load: {exc}")


def load(model: type = ArmModel, shipped: Path | None = SHIPPED, cache: Path | None = CACHE,
         compiler=None) -> Loaded:
    """The compiled RK4 step of ``model``: from ``shipped`` (``<name><EXT_SUFFIX>``), else from ``cache``,
    compiled there first with ``compiler`` if it is missing (no compiling without both). Never raises:
    when there is no step, :attr:`Loaded.origin` says why."""
    try:
        source = generate(model)
    except TracingError as exc:
        return Loaded(None, str(exc))
    if shipped is not None and (shipped / f"{source.name}{EXT_SUFFIX}").is_file():
        return _import(source.name, shipped / f"{source.name}{EXT_SUFFIX}")
    if cache is None or compiler is None:
        why = "no C compiler" if cache is not None else "no build cache (not run from the repository)"
        return Loaded(None, f"no compiled RK4 step {source.name} in {shipped} and {why}")
    try:
        target = cache_path(source, cache, compiler)
        if not target.is_file():
            compile_module(source, target, compiler)
    except (KernelBuildError, OSError) as exc:
        return Loaded(None, f"the RK4 step did not build: {exc}")
    return _import(source.name, target)


@functools.cache
def compiled_step() -> Loaded:
    """This process's compiled step of :class:`~fmu_plant.arm.ArmModel`: shipped, cached, or compiled into
    the cache with :func:`fmu_common.toolchain.find_compiler`'s compiler, once (:func:`load`)."""
    return load(compiler=find_compiler() if CACHE is not None else None)


def shipped_files(compiler) -> dict[str, bytes]:
    """The compiled step of :class:`~fmu_plant.arm.ArmModel` for an FMU's ``resources/``, by path
    (``fmu_plant/compiled/<name><EXT_SUFFIX>``), built with ``compiler``; raises :class:`KernelBuildError`
    (also when the dynamics do not trace)."""
    try:
        source = generate()
    except TracingError as exc:
        raise KernelBuildError(str(exc)) from exc
    with tempfile.TemporaryDirectory(prefix="kernel_") as d:
        lib = compile_module(source, Path(d) / f"{source.name}{EXT_SUFFIX}", compiler)
        return {f"{SHIPPED.parent.name}/{SHIPPED.name}/{lib.name}": lib.read_bytes()}
