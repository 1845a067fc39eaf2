"""The conditions on parameters that no declared bound expresses (fmu_common.rules: fmu_plant.arm.ARM_RULES,
fmu_trajectory.trajectory.TRAJECTORY_RULES):
the C traced from each rule (fmu_common.codegen.rule_c) refuses exactly the values Python refuses, with the
same message; ArmParams raises the rule's message."""
import ctypes
import random
import re
import tempfile
from pathlib import Path

import pytest

from fmu_common.codegen import FLAGS, KernelBuildError, rule_c
from fmu_common.errors import InvalidParameterError
from fmu_common.rules import Rule
from fmu_common.toolchain import build_library
from fmu_plant.arm import ARM_RULES, ArmParams
from fmu_trajectory.trajectory import TRAJECTORY_RULES

from plain_c import compiler

NUMBER = re.compile(r"-?\d+(\.\d*)?(e[-+]?\d+)?")
RULES = {**{f"arm.{k}": r for k, r in ARM_RULES.items()},
         **{f"{kind}.{i}": r for kind, rules in TRAJECTORY_RULES.items() for i, r in enumerate(rules)}}


def _values(rng: random.Random, n: int) -> list[tuple]:
    """Cases near each rule's boundaries: small integers and halves (exact ties), tiny offsets, random."""
    base = (0.0, 0.5, 1.0, 2.0, 3.0, 0.25, 1e-13, -1e-13, 4.0)
    out = [tuple(rng.choice(base) for _ in range(n)) for _ in range(3000)]
    out += [tuple(rng.uniform(-0.5, 3.0) for _ in range(n)) for _ in range(3000)]
    # on the triangle's edge: a + p = n within the tolerance, and just outside it
    out += [(a, p, a + p + d)[:n] + (0.0,) * max(0, n - 3) for a in (0.1, 2.0) for p in (0.3, 5.0)
            for d in (0.0, 1e-13, 1e-11, -1e-11)]
    return out


class CRule:
    """One rule's traced C as ``int check(const double *x, char *why, size_t size)``, called through ctypes."""

    def __init__(self, rule: Rule, prefix: str) -> None:
        self.dir = tempfile.TemporaryDirectory(prefix="rule_c_")
        src = Path(self.dir.name) / "rule.c"
        refs = [f"x[{i}]" for i in range(len(rule.names))]
        src.write_text("#include <stdio.h>\n#include <math.h>\n"
                       "int check(const double *x, char *why, size_t size)\n{\n"
                       + rule_c(rule, refs, prefix) + "\n    return 0;\n}\n")
        lib = build_library(compiler(), (*FLAGS, "-Werror", "-Wno-error=unused-variable"), [src],
                            Path(self.dir.name) / "rule.so", KernelBuildError, libs=("-lm",))
        self.lib = ctypes.CDLL(str(lib))
        self.lib.check.restype = ctypes.c_int
        self.n = len(rule.names)

    def __call__(self, values) -> str | None:
        why = ctypes.create_string_buffer(512)
        refused = self.lib.check((ctypes.c_double * self.n)(*values), why, 512)
        return why.value.decode() if refused else None


@pytest.mark.parametrize("name", sorted(RULES))
def test_the_traced_c_of_a_rule_refuses_what_python_refuses_with_its_message(name):
    rule = RULES[name]
    c = CRule(rule, "nominal.")
    cases = _values(random.Random(name), len(rule.names))
    refused = 0
    for values in cases:
        try:
            rule.check(*values, prefix="nominal.")
            want = None
        except InvalidParameterError as e:
            want = str(e)
        got = c(values)
        assert (got is None) == (want is None), (values, got, want)
        if want is not None:
            refused += 1
            assert NUMBER.sub("#", got) == NUMBER.sub("#", want)
            # %.17g and repr print the same doubles
            assert [float(m.group()) for m in NUMBER.finditer(got)] == [float(m.group()) for m in
                                                                        NUMBER.finditer(want)]
    assert 0 < refused < len(cases)                     # both sides of the boundary were tried


@pytest.mark.parametrize("kwargs, name", [
    ({"lc2": 0.9}, "lc2"), ({"lc3": -0.1}, "lc3"), ({"I2": (0.1, 0.1, 1.0)}, "I2"), ({"I3": (1.0, 0.1, 0.1)}, "I3"),
    ({"load_com": (0.0, 0.2, 0.0)}, "load_com"), ({"load_inertia": (1.0, 0.0, 0.0)}, "load_inertia"),
    ({"load_inertia": (0.1, 0.1, 0.1), "load_inertia_xz": 0.2}, "load_inertia")])
def test_arm_params_raise_the_rules_message(kwargs, name):
    p = ArmParams()
    rule = ARM_RULES[name]
    merged = {**{f: getattr(p, f) for f in ("lc2", "lc3", "l2", "l3", "I2", "I3", "load_com", "load_inertia",
                                            "load_inertia_xz")}, **kwargs}
    flat = {"lc2": merged["lc2"], "l2": merged["l2"], "lc3": merged["lc3"], "l3": merged["l3"],
            "load_inertia_xz": merged["load_inertia_xz"],
            **{f"{b}[{i + 1}]": merged[b][i] for b in ("I2", "I3", "load_com", "load_inertia") for i in range(3)}}
    message = rule.explain(*(float(flat[n]) for n in rule.names))
    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        ArmParams(**kwargs)


def test_a_rule_message_becomes_a_c_format_with_the_prefix_and_its_values_in_order():
    rule = Rule(("a", "b"), lambda xp, a, b: a > b, "{p}a = {0} must not exceed {p}b = {1} (100% sure)")
    assert rule.printf("nominal.") == ("nominal.a = %.17g must not exceed nominal.b = %.17g (100%% sure)", (0, 1))
    assert rule.explain(2.0, 1.0) == "a = 2.0 must not exceed b = 1.0 (100% sure)"
    with pytest.raises(InvalidParameterError, match=r"^x\.a = 2\.0 must not exceed x\.b = 1\.0"):
        rule.check(2.0, 1.0, prefix="x.")
    rule.check(1.0, 2.0)
