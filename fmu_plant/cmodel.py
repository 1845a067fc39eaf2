"""The ``model.c`` of the plant's C FMUs (``fmu_common/c/model.h``): the paper's ArmPlant and the plant of every arm
described as data, from one template sized by the unit's declared variables and its traced functions.

No equation is written here: each arm's model supplies its traced functions (:mod:`fmu_plant.kernel`,
:mod:`fmu_plant.chain_kernel`), the layout of its coefficients and its checks (a :class:`PlantArm`). The C
written here is what :class:`~fmu_plant.plant.ArmPlantCore` decides without an equation: the choice of the payload
model, the initial state ``q0 + qd0``, the refusal of a step whose result is not finite, and where each value
lives. Imports :mod:`fmu_common` and :mod:`fmu_plant`.
"""
from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

from fmu_common.codegen import MODEL_CFLAGS as CFLAGS, c_macro, c_unit, rule_c, selection_c

from .arm import ARM_RULES, COEFFICIENT_PARAMS, LOAD_MODELS
from .chain import parameter_names
from .kernel import coefficients_function, grip_function, rk4_function, saturate_function, tip_function

__all__ = ["ARM_FIELDS", "CFLAGS", "PlantArm", "arm_checks", "paper_arm", "described_arm", "plant_model_c",
           "model_c", "chain_fields", "described_model_c"]

# the FMI variables of ArmParams' scalar fields, in the order of fmu_plant.arm.COEFFICIENT_PARAMS
ARM_FIELDS = ("I1", "h0", "m2", "m3", "l2", "l3", "lc2", "lc3", "I2[1]", "I2[2]", "I2[3]", "I3[1]", "I3[2]",
              "I3[3]", "friction[1]", "friction[2]", "friction[3]", "g", "m_load", "load_com[1]", "load_com[3]",
              "load_inertia[1]", "load_inertia[2]", "load_inertia[3]", "load_inertia_xz")
assert len(ARM_FIELDS) == len(COEFFICIENT_PARAMS)
# what the C plant does not implement (the measurement noise's integer RNG):
# a value other than the default is refused, naming it, never ignored
UNSUPPORTED_PARAMS = ("noise_seed", "q_noise", "qd_noise", "q_resolution", "qd_resolution")
_INTEGERS = ("substeps", "load_model", "noise_seed")       # the plant's Integer variables; the rest are Reals


@dataclass(frozen=True)
class PlantArm:
    """What the C plant of one arm is made of beside the template: its traced functions and how their coefficients
    are kept (the hooks of :func:`plant_model_c`).

    ``functions`` are the traced ``saturate``, ``rk4_step``, ``tip`` and ``grip`` (and any the hooks call), named
    ``prefix`` + their name in C. ``cache`` lays out the coefficients in the model's cache, each part named as the
    traced functions' argument that reads it (a function's trailing arguments whose names are parts of ``cache``
    are given those parts); ``swapped`` is the part the payload changes, read from part ``empty`` while the
    gripper is open. ``fields`` are the FMI variables of the coefficient parameters (the traced order),
    ``rules`` the checks the declared bounds cannot express. ``locals`` declares what the hooks use in
    ``model_setup`` (lines, each ending in a newline); ``params(real)`` is the C that reads the parameters
    (``real(name)``: a variable's C expression), ``coefficients`` the C that fills ``double cache[]`` after
    ``int load`` (the payload model's position in :data:`~fmu_plant.arm.LOAD_MODELS`) is chosen. ``title`` names
    the unit in the file's first line, ``c_unit`` and ``python_unit`` in the refusal of the measurement noise."""

    title: str
    prefix: str
    functions: tuple
    origin: str
    cache: tuple
    swapped: str
    fields: tuple
    rules: tuple
    locals: str
    params: Callable[[Callable[[str], str]], str]
    coefficients: str
    c_unit: str
    python_unit: str

    def function(self, name: str):
        return next(f for f in self.functions if f.name == name)

    def offsets(self) -> dict[str, int]:
        """Each part of :attr:`cache` by name: its offset."""
        out, k = {}, 0
        for name, size in self.cache:
            out[name] = k
            k += size
        return out


def arm_checks(ref, prefix: str = "") -> str:
    """The C of :data:`~fmu_plant.arm.ARM_RULES`, the checks of :class:`~fmu_plant.arm.ArmParams` that the declared
    bounds cannot express (a centre of mass on its link, the inertias of rigid bodies), each traced from its
    one definition (:func:`fmu_common.codegen.rule_c`): ``ref(name)`` is the C expression of the parameter
    ``name``, ``prefix`` is put before the names in the messages."""
    return "\n".join(rule_c(rule, [ref(n) for n in rule.names], prefix) for rule in ARM_RULES.values())


def unsupported_c(ref, c_unit: str = "the C ArmPlant", python_unit: str = "the pythonfmu ArmPlant") -> str:
    """The C refusing a parameter of :data:`UNSUPPORTED_PARAMS` that is not its default (``ref(name)``: its C
    expression; ``noise_seed`` is the Integer)."""
    lines = []
    for n in UNSUPPORTED_PARAMS:
        fmt = "%d" if n == "noise_seed" else "%.17g"
        lines.append(f"    if ({ref(n)} != 0) {{\n        snprintf(why, size, \"{n} = {fmt}: the measurement noise is "
                     f"not implemented by {c_unit} (only 0, no noise; use {python_unit})\", {ref(n)});"
                     f"\n        return 1;\n    }}")
    return "\n".join(lines)


def paper_arm() -> PlantArm:
    """The hooks of the paper's arm (:class:`~fmu_plant.arm.ArmModel`, ArmPlant): the cache holds the packed
    coefficients of the arm with its payload (:func:`~fmu_plant.kernel.coefficients_function`'s geometry, inertial,
    friction), then the inertial coefficients without it (``empty``), both of the chosen payload model."""
    coefficients = replace(coefficients_function(), finite=False)
    functions = tuple(replace(f(), finite=False) for f in (saturate_function, rk4_function, tip_function,
                                                           grip_function))
    layout, inertial, prm = coefficients.layout, "inertial", len(ARM_FIELDS)
    start = {name: sum(s for _, s in layout[:k]) for k, (name, _) in enumerate(layout)}
    size = dict(layout)[inertial]

    def params(real) -> str:
        return (f"    {{\n{chr(10).join(f'        prm[{i}] = {real(n)};' for i, n in enumerate(ARM_FIELDS))}\n    }}"
                f"\n    memcpy(empty, prm, sizeof prm);\n    empty[{ARM_FIELDS.index('m_load')}] = 0.0;")

    # the arm with its payload, and without (m_load = 0: the gripper open), in the same payload model
    modes = " else ".join(f'if (load == {k}) {{\n'
                          f'        arm_coefficients(prm, {float(mode == "mass")!r}, cache);\n'
                          f'        arm_coefficients(empty, {float(mode == "mass")!r}, without);\n    }}'
                          for k, mode in enumerate(LOAD_MODELS))
    modes = (f"    {modes}\n    memcpy(cache + {coefficients.n_out}, without + {start[inertial]}, "
             f"{size} * sizeof(double));")
    return PlantArm(
        title="ArmPlant", prefix="arm_", functions=(coefficients, *functions),
        origin="fmu_plant.arm.model_coefficients, fmu_plant.arm.ArmEquations.saturate and tip, "
        "fmu_plant.integration.rk4_step and capture",
        cache=(*layout, ("empty", size)), swapped=inertial, fields=ARM_FIELDS, rules=tuple(ARM_RULES.values()),
        locals=f"    double prm[{prm}], empty[{prm}], without[{coefficients.n_out}];\n", params=params,
        coefficients=modes,
        c_unit="the C ArmPlant", python_unit="the pythonfmu ArmPlant")


# the FMI names of fmu_plant.chain.parameter_names' entries (a traced function's parameter array), by key
_CHAIN_KEYS = {"l": "length", "m": "mass", "lc": "com", "I": "inertia", "friction": "friction"}


def chain_fields(n: int) -> tuple:
    """The plant FMU's variables of :func:`fmu_plant.chain.parameter_names` of ``n`` joints, in that order
    (``l2`` is ``length[2]``)."""
    out = []
    for name in parameter_names(n):
        key = name.rstrip("0123456789")
        out.append(f"{_CHAIN_KEYS[key]}[{name[len(key):]}]" if key in _CHAIN_KEYS and key != name else name)
    return tuple(out)


def described_arm(arm: str) -> PlantArm:
    """The hooks of the arm described by ``fmu_plant/arms/<arm>.toml`` (:class:`~fmu_plant.chain.ChainModel`):
    the cache holds the chain's parameters (:func:`~fmu_plant.chain.parameter_names`), the same without the
    payload (``empty``), and the payload model's flag (``mass``: 1.0 a point mass, 0.0 its weight only), as
    :mod:`fmu_plant.chain_kernel`'s functions take them."""
    from . import chain_kernel
    from .chain import load_description
    from .parameters import com_rules

    d = load_description(arm)
    n = d.n
    fields = chain_fields(n)
    npar = len(fields)
    functions = tuple(replace(f(n), finite=False) for f in (chain_kernel.saturate_function,
                                                            chain_kernel.rk4_function, chain_kernel.tip_function,
                                                            chain_kernel.grip_function))

    def params(real) -> str:
        return ("\n".join(f"    cache[{i}] = {real(name)};" for i, name in enumerate(fields))
                + f"\n    memcpy(cache + {npar}, cache, {npar} * sizeof(double));"
                f"\n    cache[{npar + fields.index('m_load')}] = 0.0;          /* the chain without its payload */")

    return PlantArm(
        title=f"the plant of the arm {arm} (fmu_plant/arms/{arm}.toml, {n} joints)", prefix="chain_",
        functions=functions,
        origin="fmu_plant.chain.ChainEquations.saturate and tip, fmu_plant.integration.rk4_step and capture",
        cache=(("params", npar), ("empty", npar), ("mass", 1)), swapped="params", fields=fields,
        rules=com_rules(n), locals="", params=params,
        coefficients=f"    cache[{2 * npar}] = load == {LOAD_MODELS.index('mass')} ? 1.0 : 0.0;       "
        "/* \"mass\": a point mass, \"weight\": its weight only */",
        c_unit=f"the C plant of {arm}", python_unit="the pythonfmu FMU")


_TEMPLATE = r"""/* model.c of @TITLE@.
 * Generated by fmu_plant/cmodel.py; do not edit. Every function below but the last three is traced from the
 * Python code it names (one line per floating-point operation, in Python's order); compile with @FLAGS@. */
#include <stdio.h>
#include <string.h>

#include "model.h"

#INDICES#

const size_t model_n_state = @NSTATE@;          /* x = (@XNAMES@), the gripper (1.0 closed) */
/* the coefficients: @CACHE@ */
const size_t model_n_cache = @NCACHE@;

@FUNCTIONS@
/* -------------------------------------------------------------- the parameters' checks, ArmPlantCore */
int model_setup(ModelData *m, int reset_state, char *why, size_t size)
{
    const double *r = m->real;
    int load;
    double cache[@NCACHE@];
@LOCALS@@CHECKS@
@UNSUPPORTED@
@PARAMS@
@CHOOSE@
@COEFFICIENTS@
    memcpy(m->cache, cache, sizeof cache);
    if (reset_state) {
@RESET@
        m->state[@NS@] = 1.0;                    /* the gripper holds the payload */
    }
    return 0;
}

int model_do_step(ModelData *m, double t, double h, char *why, size_t size)
{
    const double *r = m->real;
    const double tau[@N@] = {@TAU@};
    const double tau_max[@N@] = {@TAUMAX@};
    double applied[@N@], x[@NS@], g[@NSTATE@];
    const double *@SWAPPED@;
    (void)t;
    /* the gripper acts at t, before the step (fmu_plant.integration.capture); its state is committed with the step's */
    @P@grip(m->state, m->state[@NS@], r[R_GRIP], @GRIP@, g);
    @SWAPPED@ = g[@NS@] >= 0.5 ? @LOADED@ : @EMPTY@;
    @P@saturate(tau, tau_max, applied);
    @P@rk4_step(g, applied, h, (long)m->integer[I_SUBSTEPS], @RK4@, x);
    for (int i = 0; i < @NS@; ++i) {
        if (!isfinite(x[i])) {
            snprintf(why, size, "plant state diverged to (@XFMT@) under tau = "
                     "(@TFMT@)",
                     @XARGS@, @TARGS@);
            return 1;
        }
    }
    memcpy(m->state, x, sizeof x);
    m->state[@NS@] = g[@NS@];
    return 0;
}

int model_outputs(ModelData *m, char *why, size_t size)
{
    double pv[@NPV@];
    double *r = m->real;
    (void)why;
    (void)size;
    @P@tip(m->state, @TIP@, pv);
@OUTPUTS@
    return 0;
}
"""


def _count(index: Mapping[str, int], base: str) -> int:
    """How many elements ``base[1] .. base[k]`` the unit declares."""
    return sum(1 for name in index if re.fullmatch(rf"{re.escape(base)}\[\d+\]", name))


def plant_model_c(index: Mapping[str, int], arm: PlantArm) -> str:
    """The ``model.c`` of the plant of ``arm`` (:func:`paper_arm`, :func:`described_arm`): the template sized by
    the unit's declared variables (``index`` maps each variable's name to its position among the variables of
    its type, :func:`fmu_common.cfmu.c_variables`): ``n`` joints (``tau[1] .. tau[n]``) and ``m`` task axes
    (``p[1] .. p[m]``), checked against the traced functions' layouts. Raises ``ValueError`` where they differ."""
    n, m = _count(index, "tau"), _count(index, "p")
    rk4, tip, grip = arm.function("rk4_step"), arm.function("tip"), arm.function("grip")
    ns = rk4.n_out
    if [s for _, s in rk4.layout] != [n, n] or [s for _, s in tip.layout] != [m, m] or grip.n_out != ns + 1:
        raise ValueError(f"the traced functions of {arm.title} (state {rk4.layout}, tip {tip.layout}, gripper "
                         f"{grip.n_out}) do not fit its variables: {n} joints, {m} task axes")
    used: dict[str, None] = {}

    def real(name: str) -> str:
        used[name] = None
        return f"r[R_{c_macro(name)}]"

    def integer(name: str) -> str:
        used[name] = None
        return f"m->integer[I_{c_macro(name)}]"

    offsets = arm.offsets()
    cache = dict(arm.cache)

    def part(name: str) -> str:
        return "m->cache" if offsets[name] == 0 else f"m->cache + {offsets[name]}"

    def coefficients(function, swapped: bool = False) -> str:
        """The C arguments of ``function``'s trailing parameters that are parts of the cache."""
        tail = []
        for p in reversed(function.params):
            if p.name not in cache:
                break
            if p.size not in (0, cache[p.name]) or (p.size == 0 and cache[p.name] != 1):
                raise ValueError(f"{arm.prefix}{function.name}'s {p.name} has {p.size} floats, the cache "
                                 f"{cache[p.name]}")
            tail.append(arm.swapped if swapped and p.name == arm.swapped else
                        f"m->cache[{offsets[p.name]}]" if p.size == 0 else part(p.name))
        return ", ".join(reversed(tail))

    state = [(b, k * n) for k, (b, _) in enumerate(rk4.layout)]       # q, qd
    reset = [f"        m->state[{k + i}] = {real(f'{b}0[{i + 1}]')};" for b, k in state for i in range(n)]
    outs = [f"    {real(f'{b}[{i + 1}]')} = m->state[{k + i}];" for b, k in state for i in range(n)]
    outs += [f"    {real(f'{b}[{i + 1}]')} = pv[{j * m + i}];" for j, (b, _) in enumerate(tip.layout)
             for i in range(m)]
    checks = "\n".join(rule_c(rule, [real(x) for x in rule.names]) for rule in arm.rules)
    unsupported = unsupported_c(lambda x: integer(x) if x in _INTEGERS else real(x), arm.c_unit, arm.python_unit)
    values = {
        "TITLE": arm.title, "FLAGS": " ".join(CFLAGS), "P": arm.prefix,
        "FUNCTIONS": c_unit(arm.functions, arm.origin, prefix=arm.prefix, static=True),
        "CHECKS": checks, "UNSUPPORTED": unsupported, "LOCALS": arm.locals, "PARAMS": arm.params(real),
        "CHOOSE": selection_c(integer("load_model"), "load_model", LOAD_MODELS, "load"),
        "COEFFICIENTS": arm.coefficients, "RESET": "\n".join(reset), "OUTPUTS": "\n".join(outs),
        "TAU": ", ".join(real(f"tau[{i}]") for i in range(1, n + 1)),
        "TAUMAX": ", ".join(real(f"tau_max[{i}]") for i in range(1, n + 1)),
        "GRIP": coefficients(grip), "RK4": coefficients(rk4, swapped=True), "TIP": coefficients(tip),
        "SWAPPED": arm.swapped, "LOADED": part(arm.swapped), "EMPTY": part("empty"),
        "XFMT": ", ".join(["%.17g"] * ns), "TFMT": ", ".join(["%.17g"] * n),
        "XARGS": ", ".join(f"x[{i}]" for i in range(ns)), "TARGS": ", ".join(f"applied[{i}]" for i in range(n)),
        "XNAMES": ", ".join(f"{b}_1 .. {b}_{n}" for b, _ in rk4.layout),
        "CACHE": ", ".join(f"{name} ({size})" for name, size in arm.cache),
        "NSTATE": str(grip.n_out), "NS": str(ns), "NCACHE": str(sum(cache.values())), "NPV": str(tip.n_out),
        "N": str(n)}
    real("grip")
    integer("substeps")
    text = _TEMPLATE
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    if "@" in text:
        at = text.index("@")
        raise ValueError(f"unfilled placeholder near {text[at:at + 30]!r}")
    reals = sorted((x for x in used if x not in _INTEGERS), key=index.__getitem__)
    integers = sorted((x for x in used if x in _INTEGERS), key=index.__getitem__)
    indices = [f"#define R_{c_macro(x)} {index[x]}" for x in reals] + [f"#define I_{c_macro(x)} {index[x]}"
                                                                       for x in integers]
    return text.replace("#INDICES#", "\n".join(indices))


def model_c(index: Mapping[str, int]) -> str:
    """The ``model.c`` of ArmPlant (:func:`plant_model_c` of :func:`paper_arm`)."""
    return plant_model_c(index, paper_arm())


def described_model_c(index: Mapping[str, int], arm: str) -> str:
    """The ``model.c`` of the plant of the arm described by ``fmu_plant/arms/<arm>.toml`` (:func:`plant_model_c`
    of :func:`described_arm`)."""
    return plant_model_c(index, described_arm(arm))
