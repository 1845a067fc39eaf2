"""The tracer's operations (fmu_common.codegen) compiled as plain C are Python's to the bit, over random and
edge-case inputs, and the plain-C functions report what Python would raise as their status."""
import math
import random

import pytest

from fmu_common.codegen import (STATUS_INPUT, STATUS_OK, STATUS_OUTPUT, TRACE, CArg, CFunction, Trace, TracingError,
                                c_function, c_signature, c_unit, outputs)
from fmu_common.xp import MATH, NUMPY

from plain_c import Unit, bits

EDGES = (0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1.5, 2.0, 3.0, -3.0, 4.0, 0.1, 1e-300, -1e-300, 5e-324, -5e-324,
         2.2250738585072014e-308, 1e300, -1e300, 1.7976931348623157e308, 7.0, 1 / 3, math.pi, -math.pi, 0.3, 0.15,
         2.0 ** 52 + 1.0, 2.0 ** 53, 4503599627370495.5, 0.9999999999999999, 1.0000000000000002)


def numbers(rng: random.Random, n: int) -> list[float]:
    """Random floats over many magnitudes and signs, integers, half-integers and the edge cases."""
    out = list(EDGES)
    while len(out) < n:
        kind = rng.random()
        if kind < 0.5:
            out.append(rng.choice((-1, 1)) * rng.random() * 10.0 ** rng.randint(-8, 8))
        elif kind < 0.7:
            out.append(float(rng.randint(-20, 20)))
        elif kind < 0.8:
            out.append(rng.randint(-20, 20) + 0.5)
        else:
            out.append(rng.uniform(-4.0, 4.0))
    return out


def pairs(rng: random.Random, n: int) -> list[tuple[float, float]]:
    """Pairs: independent, equal (ties), of opposite sign, a zero against the other zero, neighbours."""
    xs = numbers(rng, n)
    out = [(a, b) for a in EDGES[:12] for b in EDGES[:12]]
    for a in xs:
        b = rng.choice(xs)
        out += [(a, b), (a, a), (a, -a), (a, math.nextafter(a, math.inf))]
    return out


BINARY = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b, "div": lambda a, b: a / b,
    "pow": lambda a, b: a ** b, "floordiv": lambda a, b: a // b,
    "lt": lambda a, b: a < b, "le": lambda a, b: a <= b, "gt": lambda a, b: a > b, "ge": lambda a, b: a >= b,
    "eq": lambda a, b: a == b, "ne": lambda a, b: a != b,
}


def traced_binary(name: str, xp) -> CFunction:
    trace = Trace()
    a, b = trace.input("a"), trace.input("b")
    ops = {"min": xp.minimum, "max": xp.maximum, "atan2": xp.atan2, "floordiv": xp.floordiv, "hypot": xp.hypot}
    value = ops[name](a, b) if name in ops else BINARY[name](a, b)
    body, shape = outputs(trace, (value,))
    return CFunction(name, f"a {name} b", (CArg("a"), CArg("b")), tuple(body), shape, finite=False)


def python_binary(name: str, a: float, b: float):
    ops = {"min": MATH.minimum, "max": MATH.maximum, "atan2": MATH.atan2, "floordiv": MATH.floordiv,
           "hypot": MATH.hypot}
    return ops[name](a, b) if name in ops else BINARY[name](a, b)


NAMES = ("add", "sub", "mul", "div", "pow", "floordiv", "lt", "le", "gt", "ge", "eq", "ne", "min", "max", "atan2",
         "hypot")


@pytest.fixture(scope="module")
def binary_unit():
    functions = [traced_binary(n, TRACE) for n in NAMES]
    return Unit(c_unit(functions, "tests/test_codegen.py", prefix="op_"), functions, "op_")


@pytest.mark.parametrize("name", NAMES)
def test_each_binary_operation_is_pythons_to_the_bit(binary_unit, name):
    rng = random.Random(NAMES.index(name))
    compared = 0
    for a, b in pairs(rng, 3000):
        try:
            expected = python_binary(name, a, b)
        except (ZeroDivisionError, OverflowError, ValueError):
            continue                                    # Python raises: the C status decides (tested elsewhere)
        if isinstance(expected, complex):
            continue                                    # a negative base's fractional power
        status, (got,) = binary_unit(name, a, b)
        assert status == STATUS_OK
        assert bits((got,)) == bits((float(expected),)), (name, a, b, got, expected)
        compared += 1
    assert compared > 5000


UNARY = {"sin": (TRACE.sin, math.sin), "cos": (TRACE.cos, math.cos), "sqrt": (TRACE.sqrt, math.sqrt),
         "acos": (TRACE.acos, math.acos), "expm1": (TRACE.expm1, math.expm1), "abs": (abs, abs),
         "neg": (lambda x: -x, lambda x: -x),
         "floor_by_one": (lambda x: x // 1.0, lambda x: x // 1.0)}


@pytest.fixture(scope="module")
def unary_unit():
    functions = []
    for name, (traced, _) in UNARY.items():
        trace = Trace()
        body, shape = outputs(trace, (traced(trace.input("x")),))
        functions.append(CFunction(name, name, (CArg("x"),), tuple(body), shape, finite=False))
    return Unit(c_unit(functions, "tests/test_codegen.py", prefix="op_"), functions, "op_")


@pytest.mark.parametrize("name", sorted(UNARY))
def test_each_function_is_pythons_to_the_bit(unary_unit, name):
    rng = random.Random(7)
    xs = numbers(rng, 5000) + [rng.uniform(-1.0, 1.0) for _ in range(2000)]
    compared = 0
    for x in xs:
        try:
            expected = UNARY[name][1](x)
        except (ValueError, OverflowError):
            continue
        status, (got,) = unary_unit(name, x)
        assert status == STATUS_OK and bits((got,)) == bits((expected,)), (name, x, got, expected)
        compared += 1
    assert compared > 2000


def test_fma_is_one_rounding_in_python_and_in_c():
    """``xp.fma`` of MATH (exact integers) and the traced C's ``fma`` against each other, and the one rounding:
    ``fma(x, y, -x * y)`` is the product's rounding error (a Dekker product), where ``x * y - x * y`` is 0."""
    trace = Trace()
    x, y, z = (trace.input(n) for n in "xyz")
    body, shape = outputs(trace, (TRACE.fma(x, y, z),))
    fn = CFunction("fma", "fma", (CArg("x"), CArg("y"), CArg("z")), tuple(body), shape, finite=False)
    unit = Unit(c_unit([fn], "tests/test_codegen.py", prefix="op_"), [fn], "op_")
    rng = random.Random(11)
    xs = numbers(rng, 3000)
    compared = 0
    for i, a in enumerate(xs):
        b, c = xs[(7 * i + 3) % len(xs)], xs[(13 * i + 5) % len(xs)]
        for third in (c, -(a * b)):
            status, (got,) = unit("fma", a, b, third)
            assert status == STATUS_OK and bits((got,)) == bits((MATH.fma(a, b, third),)), (a, b, third, got)
            compared += 1
    assert compared == 6000
    assert MATH.fma(0.1, 10.0, -1.0) == 2.0 ** -54 and 0.1 * 10.0 - 1.0 == 0.0


def selects(xp, a, b, c):
    """Every choice by value of the namespace and the Boolean algebra on comparisons."""
    lt, gt = a < b, b > c
    return (xp.where(lt, a, b), xp.clip(a, b, c), xp.where(lt & gt, 1.0, -1.0), xp.where(lt | gt, c, a),
            xp.where(lt ^ gt, a * 2.0, b), xp.where(xp.where(lt, gt, False), a, c), (a < b) * c + (b < a) * 1.5)


def test_where_clip_and_the_boolean_algebra_are_pythons_to_the_bit():
    trace = Trace()
    values = selects(TRACE, trace.input("a"), trace.input("b"), trace.input("c"))
    body, shape = outputs(trace, values)
    f = CFunction("selects", "selects", (CArg("a"), CArg("b"), CArg("c")), tuple(body), shape, finite=False)
    unit = Unit(c_unit([f], "tests/test_codegen.py", prefix="op_"), [f], "op_")
    rng = random.Random(3)
    xs = numbers(rng, 400)
    for _ in range(6000):
        a, b, c = rng.choice(xs), rng.choice(xs), rng.choice(xs)
        if rng.random() < 0.2:
            b = a if rng.random() < 0.5 else -a
        status, got = unit("selects", a, b, c)
        assert status == STATUS_OK and bits(got) == bits(selects(MATH, a, b, c)), (a, b, c)


def test_python_min_and_max_keep_the_first_argument_on_a_tie_and_numpy_batches_agree():
    import numpy as np

    assert math.copysign(1.0, MATH.minimum(-0.0, 0.0)) == -1.0 and math.copysign(1.0, MATH.minimum(0.0, -0.0)) == 1.0
    a = np.array([-0.0, 0.0, 1.0, 2.0])
    b = np.array([0.0, -0.0, 1.0, 1.0])
    assert bits(NUMPY.minimum(a, b)) == bits(MATH.minimum(x, y) for x, y in zip(a, b))
    assert bits(NUMPY.maximum(a, b)) == bits(MATH.maximum(x, y) for x, y in zip(a, b))
    assert bits(NUMPY.floordiv(np.array([7.0, -7.0, 0.0]), np.array([2.0, 2.0, -3.0]))) == bits((3.0, -4.0, -0.0))


def test_a_plain_c_function_returns_a_status_where_python_raises_and_leaves_out_untouched():
    trace = Trace()
    x, y = trace.input("x"), trace.input("y")
    flag = x > 100.0                                # a traced status
    body, shape = outputs(trace, (x / y, TRACE.sqrt(x)))
    f = CFunction("f", "x / y and sqrt(x)", (CArg("x"), CArg("y")), tuple(body), shape,
                  layout=(("q", 1), ("r", 1)), status=((flag.ref, 3, "x > 100"),))
    text = c_function(f, name="op_f")
    assert c_signature(f, "op_f") == "int op_f(double x, double y, double *out)" and c_signature(f, "op_f") in text
    assert "out: q = out[0], r = out[1]" in text and "3 x > 100" in text
    unit = Unit(c_unit([f], "tests/test_codegen.py", prefix="op_"), [f], "op_")
    assert unit("f", 4.0, 2.0) == (STATUS_OK, (2.0, 2.0))
    status, out = unit("f", 1.0, 0.0)                 # 1 / 0: Python raises, the result is not finite
    assert status == STATUS_OUTPUT and all(math.isnan(v) for v in out)
    assert unit("f", -1.0, 1.0)[0] == STATUS_OUTPUT    # sqrt(-1): NaN
    assert unit("f", math.inf, 1.0)[0] == STATUS_INPUT
    assert unit("f", 400.0, 1.0)[0] == 3


def test_choices_by_value_without_where_are_refused():
    trace = Trace()
    a = trace.input("a")
    with pytest.raises(TracingError, match="truth test on the traced Boolean"):
        max([a, 1.0])
    with pytest.raises(TracingError, match=r"where\(\) chooses on"):
        TRACE.where(a, 1.0, 2.0)
    with pytest.raises(TracingError, match="truth test on the traced Boolean"):
        assert (a < 1.0) and (a > 0.0)


def test_the_traced_hypot_is_pythons_not_the_c_librarys(binary_unit):
    """math.hypot is CPython's own algorithm; the C library's hypot differs from it in the last bit for some
    inputs, the traced one for none of 300,000 (random magnitudes, close and far coordinates, subnormals)."""
    import ctypes
    import ctypes.util

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.hypot.restype, libm.hypot.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
    rng = random.Random(99)
    differ_libm = 0
    for i in range(300_000):
        kind = i % 4
        if kind == 0:
            a, b = rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0)
        elif kind == 1:
            a = rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-300, 300)
            b = a * rng.uniform(-1e-8, 1e8)
        elif kind == 2:
            a, b = rng.uniform(0.5, 1.5), rng.uniform(-1e-9, 1e-9)
        else:
            a, b = rng.uniform(-1.0, 1.0) * 1e-310, rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-320, -300)
        want = math.hypot(a, b)
        status, (got,) = binary_unit("hypot", a, b)
        assert got == want, (a, b)
        differ_libm += libm.hypot(a, b) != want
    assert differ_libm > 0          # the C library's is not Python's: replicating it is needed


def test_a_header_declares_the_units_functions_and_compiles_with_it(tmp_path):
    from fmu_common.codegen import FLAGS, KernelBuildError, c_header
    from fmu_common.toolchain import build_library
    from fmu_controller import law_kernel
    from plain_c import compiler

    functions = (law_kernel.gains_function(), law_kernel.output_function(), law_kernel.advance_function())
    header = c_header(functions, "TSC_H", prefix="tsc_")
    for f in functions:
        assert c_signature(f, "tsc_" + f.name) + ";" in header
    (tmp_path / "tsc.h").write_text(header)
    (tmp_path / "tsc.c").write_text(law_kernel.c_source())
    (tmp_path / "use.c").write_text('#include "tsc.h"\nint use(const double *g, double *out) '
                                    '{ return tsc_advance(g, g, 0.0, g, 1.0, 1e-3, out); }\n')
    build_library(compiler(), (*FLAGS, "-Werror", "-Wno-error=unused-variable", f"-I{tmp_path}"),
                  [tmp_path / "tsc.c", tmp_path / "use.c"], tmp_path / "unit.so", KernelBuildError, libs=("-lm",))


def test_with_fallback_is_the_one_fallback_of_the_compiled_paths():
    from fmu_common.codegen import with_fallback

    def refuses(kind):
        def f(*args):
            raise kind("no")
        return f

    def python(a, b=0.0):
        return ("python", a, b)

    def python_raises(*args):
        raise KeyError("python decides")

    def add(a, b=0.0):
        return (a + b,)

    assert with_fallback(None, python) is python                 # no compiled function: Python itself
    assert with_fallback(add, python)(1.0, 2.0) == (3.0,)        # its result, as it is
    assert with_fallback(add, python, lambda r, args: ("converted", r, args))(1.0, 2.0) == \
        ("converted", (3.0,), (1.0, 2.0))
    assert with_fallback(lambda *a: None, python, refuses(KeyError))(1.0) == ("python", 1.0, 0.0)  # not finite
    for kind in (TypeError, ValueError, OverflowError):          # an argument it cannot take: Python decides
        assert with_fallback(refuses(kind), python)(1.0, 2.0) == ("python", 1.0, 2.0)
        with pytest.raises(KeyError, match="python decides") as raised:   # with its own error
            with_fallback(refuses(kind), python_raises)(1.0)
        assert raised.value.__context__ is None                  # not raised while handling the refusal
    with pytest.raises(ZeroDivisionError, match="no"):           # anything else is a bug: it propagates
        with_fallback(refuses(ZeroDivisionError), python)(1.0)
    with pytest.raises(ValueError, match="no"):                  # convert's errors are not a refusal
        with_fallback(add, python, refuses(ValueError))(1.0)
