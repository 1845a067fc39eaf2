"""The ``model.c`` of the controllers' C FMUs (``fmu_common/c/model.h``): the task-space controller of every arm
(TaskSpaceController, ``Planar2Controller``) from one template sized by the unit's declared variables, each arm's
nominal model and the paper's payload estimator as hooks (:class:`TaskSpaceArm`), and the paper arm's
JointPidController.

Imports :mod:`fmu_common`, :mod:`fmu_plant` and :mod:`fmu_controller`.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from fmu_common.cfmu import c_double
from fmu_common.codegen import MODEL_CFLAGS as CFLAGS, c_unit, rule_c, selection_c
from fmu_plant.arm import LOAD_MODELS
from fmu_plant.chain import load_description
from fmu_plant.cmodel import ARM_FIELDS, arm_checks, chain_fields
from fmu_plant.kernel import N_INERTIAL, coefficients_function
from fmu_plant.parameters import com_rules

from . import joint_kernel, law_kernel
from .controller import ESTIMATION_NEEDS_ARM
from .controller_unit import JOINT_PID_VARIABLES, TASK_SPACE_VARIABLES, described_controller_unit
from .joint_controller import LAWS
from .payload_estimator import ESTIMATORS, STATE_SIZE
from .parameters import CONTROLLER_TABLE, GAIN_PARAMS, described_controller_table

__all__ = ["CFLAGS", "task_space_model_c", "joint_model_c", "described_model_c"]

ELBOWS = ("up", "down")          # JointControllerConfig.elbow: 'down' is ArmEquations.ik's down branch
_ARRAY = {float: "real", int: "integer", bool: "boolean", str: "string"}
# nominal model: ArmModel's geometry (3), inertial (N_INERTIAL), friction (3) at NOMINAL in the cache
N_ARM = 6 + N_INERTIAL


def _refs(variables, index: Mapping[str, int]) -> dict[str, str]:
    """The C expression of each variable (its array of ModelData by its declared type, at its index)."""
    return {v.name: f"m->{_ARRAY[v.kind]}[{index[v.name]}]" for v in variables}


def _vec(ref, name: str) -> str:
    return "{" + ", ".join(ref[f"{name}[{i}]"] for i in (1, 2, 3)) + "}"


def _fail(fmt: str, *args: str, indent: str = "        ") -> str:
    return f'{indent}snprintf(why, size, "{fmt}"{"".join(", " + a for a in args)});\n{indent}return 1;'


def _select(ref: str, name: str, choices, target: str) -> str:
    """C that declares ``int target``, the 0-based position of the Integer selection ``ref``, or refuses."""
    return f"    int {target};\n" + selection_c(ref, name, choices, target)


def _functions(unit, origin: str, prefix: str, more=()) -> str:
    return c_unit((coefficients_function(), unit.gains_function(), unit.output_function(), unit.advance_function(),
                   *more), origin, prefix=prefix, static=True).replace(f"{prefix}coefficients", "arm_coefficients")


def _unsupported(ref, unit: str) -> list[str]:
    """The C that refuses, naming it, each option of the task-space controller that the C ``unit`` does not
    implement where it is not the default (never ignored): another estimator than the gradient one, the velocity
    filter, the torque-limit scaling, the centre-of-mass estimate."""
    unsupported = f"is not implemented by the C {unit} (use the pythonfmu {unit})"
    gradient = ESTIMATORS.index("gradient") + 1               # the FMI Integer of the selection
    out = [f"    if ({ref['estimator']} != {gradient}) {{\n"
           + _fail(f"estimator = %d: the C {unit} implements only {gradient} (gradient); use the pythonfmu {unit}",
                   ref["estimator"]) + "\n    }",
           f"    if ({ref['velocity_filter']} != 0.0) {{\n"
           + _fail(f"velocity_filter = %.17g: the velocity filter {unsupported} (only 0, none)",
                   ref["velocity_filter"]) + "\n    }"]
    for flag, what in (("limit_scaling", "the torque-limit scaling"), ("estimate_com", "the centre-of-mass estimate")):
        out.append(f"    if ({ref[flag]}) {{\n" + _fail(f"{flag} = true: {what} {unsupported} (only false)")
                   + "\n    }")
    return out


def _gains_check(gains: str, m: str) -> str:
    """The C that designs the ``m`` axes' gains with the traced ``gains`` function into the cache and refuses, with
    :class:`~fmu_controller.controller.ControllerConfig`'s reasons, a degenerate LQR design, an unstable or a
    destabilising ``K_I``; then the estimate's bounds. The templates' ``@GAINS_CHECK@``."""
    return _GAINS_CHECK.rstrip("\n").replace("@GAINS_FN@", gains).replace("@M@", m)


_GAINS_CHECK = r"""    {
        const double dx[@M@] = @DX@, dv[@M@] = @DV@, um[@M@] = @UM@, ki[@M@] = @KI@;
        const double integral[@M@] = @INTEGRAL@;
        int rc = @GAINS_FN@(dx, dv, um, @ZETA@, integral, ki, cache + GAINS);
        if (rc >= 3 + 2 * @M@) {
            int i = rc - 3 - 2 * @M@;
            snprintf(why, size, "axis %d: dx_max = %.17g, dv_max = %.17g, u_max = %.17g give no usable LQR gains: "
                     "g_pos and g_vel must be finite and < 0 (the Bryson weights 1/x^2 leave the floating-point "
                     "range)", i + 1, dx[i], dv[i], um[i]);
            return 1;
        }
        if (rc >= 3) {
            int i = (rc - 3) / 2;
            if ((rc - 3) % 2 == 0) {
                snprintf(why, size, "K_I[%d] = %.17g is not stable: with u = ... + K_I * integral(p - p_ref) the "
                         "gain must be < 0 (the paper's 'K_I = 350' is a magnitude: use -350)", i + 1, ki[i]);
            } else {
                const double off[@M@] = {0.0};
                double g[3 * @M@];
                @GAINS_FN@(dx, dv, um, @ZETA@, off, off, g);
                snprintf(why, size, "K_I[%d] = %.17g destabilises the designed loop: Routh-Hurwitz needs "
                         "|K_I| < g_pos * g_vel = %.6g", i + 1, ki[i], g[3 * i] * g[3 * i + 1]);
            }
            return 1;
        }
        if (rc != 0) {
            snprintf(why, size, "the gains cannot be designed (code %d)", rc);
            return 1;
        }
    }
    if (!(@HAT_MIN@ <= @HAT0@ && @HAT0@ <= @HAT_MAX@)) {
        snprintf(why, size, "need m_load_hat_min <= m_load_hat0 <= m_load_hat_max, got %.17g, %.17g, %.17g",
                 @HAT_MIN@, @HAT0@, @HAT_MAX@);
        return 1;
    }
"""


_HEAD = r"""/* model.c of @NAME@: generated by fmu_controller/cmodel.py; do not edit. The functions arm_coefficients
 * and @PREFIX@* are traced from the Python code they name (one line per floating-point operation, in Python's
 * order); compile with @FLAGS@. */
#include <stdio.h>
#include <string.h>

#include "model.h"

@FUNCTIONS@
/* -------------------------------------------------------------- the configuration, the sample */
@HELPERS@
"""


def _fill(text: str, values: Mapping[str, str]) -> str:
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    if "@" in text.replace("@FLAGS@", ""):
        at = text.index("@")
        raise ValueError(f"unfilled placeholder near {text[at:at + 30]!r}")
    return text


_JOINT = _HEAD + r"""
#define GAINS 0                         /* kp[3], kd[3], ki[3] of jpc_gains */
#define LAW 9                           /* the law's position in LAWS */
#define ELBOW 10                        /* the elbow's position in ELBOWS */
#define NOMINAL 11                      /* the nominal model's geometry, inertial, friction */

const size_t model_n_state = 3;         /* the integral z */
const size_t model_n_cache = 11 + @NARM@;

int model_setup(ModelData *m, int reset_state, char *why, size_t size)
{
    double cache[11 + @NARM@];
@LAW@
@OTHER_GAINS@
@ELBOW@
@POSITIVE@
@NOMINAL@
    {
        double gains[3][3];
@GAINS@
        int rc = jpc_gains(prm, @M_LOAD_MAX@, @OMEGA@, @ZETA@, elbow == @DOWN@ ? 1.0 : 0.0, law == @PID@ ? 1.0 : 0.0,
                           gains[0], gains[1], gains[2], cache + GAINS);
        if (rc == 4) {
            snprintf(why, size, "a point of the tuning workspace is on the waist axis (elbow '%s')", ELBOWS[elbow]);
            return 1;
        }
        if (rc == 3) {
            snprintf(why, size, "no point of the tuning workspace is reachable");
            return 1;
        }
        if (rc == 2) {      /* STATUS_OUTPUT: a gain is not finite (the Python core raises on the same overflow) */
            snprintf(why, size, "omega = %.17g, zeta = %.17g give gains beyond the floating-point range", @OMEGA@,
                     @ZETA@);
            return 1;
        }
        if (rc != 0) {
            snprintf(why, size, "the gains cannot be tuned (code %d)", rc);
            return 1;
        }
    }
    cache[LAW] = (double)law;
    cache[ELBOW] = (double)elbow;
    memcpy(m->cache, cache, sizeof cache);
    if (reset_state)
        m->state[0] = m->state[1] = m->state[2] = 0.0;
    return 0;
}

/* the law at the current inputs and state: tau[3], e[3], ed[3], q_ref[3], e_q[3], saturated */
static int sample(ModelData *m, double out[16], char *why, size_t size)
{
    const double q[3] = @Q@, qd[3] = @QD@, p_ref[3] = @P_REF@, v_ref[3] = @V_REF@, a_ref[3] = @A_REF@;
    const double tau_max[3] = @TAU_MAX@, integral[3] = @INTEGRAL@;
    const double *c = m->cache;
    int rc = jpc_output(q, qd, p_ref, v_ref, a_ref, m->state, c + GAINS, c[LAW] == @PID@ ? 1.0 : 0.0,
                        @FEEDFORWARD@ ? 1.0 : 0.0, integral, c[ELBOW] == @DOWN@ ? 1.0 : 0.0, tau_max, @SINGULAR_TOL@,
                        c + NOMINAL, c + NOMINAL + 3, c + NOMINAL + @FRICTION@, out);
    if (rc == 3)
        snprintf(why, size, "singular pose q = (%.6g, %.6g, %.6g) rad: J is within singular_tol = %.3e of singular",
                 q[0], q[1], q[2], @SINGULAR_TOL@);
    else if (rc == 4)
        snprintf(why, size, "reference p_ref = (%.17g, %.17g, %.17g): on the waist axis or at a singular pose",
                 p_ref[0], p_ref[1], p_ref[2]);
    else if (rc == 5)
        snprintf(why, size, "reference p_ref = (%.17g, %.17g, %.17g) is out of reach", p_ref[0], p_ref[1], p_ref[2]);
    else if (rc != 0)
        snprintf(why, size, "joint control law gave non-finite torque at q = (%.17g, %.17g, %.17g)", q[0], q[1], q[2]);
    return rc != 0;
}

int model_do_step(ModelData *m, double t, double h, char *why, size_t size)
{
    double out[16], z[3];
    const double integral[3] = @INTEGRAL@;
    (void)t;
    if (sample(m, out, why, size))
        return 1;
    if (jpc_advance(m->state, out + 12, out[15], integral, @ANTI_WINDUP@ ? 1.0 : 0.0, h, z) != 0) {
        snprintf(why, size, "the integral diverged");
        return 1;
    }
    memcpy(m->state, z, sizeof z);
    return 0;
}

int model_outputs(ModelData *m, char *why, size_t size)
{
    double out[16];
    if (sample(m, out, why, size))
        return 1;
@OUTPUTS@
    return 0;
}
"""


def joint_model_c(index: Mapping[str, int]) -> str:
    """The ``model.c`` of JointPidController (see :func:`task_space_model_c`)."""
    ref = _refs(JOINT_PID_VARIABLES, index)
    laws = tuple(GAIN_PARAMS)
    if set(laws) != set(LAWS):
        raise ValueError(f"the gains' laws {laws} are not JointControllerConfig's {LAWS}")
    law = _select(ref["law"], "law", LAWS, "law")
    elbow = _select(ref["elbow"], "elbow", ELBOWS, "elbow")
    # parameters.joint_gains_from: a non-zero gain of the other law has no effect
    other = []
    for lw in GAIN_PARAMS:
        for lw2, params2 in GAIN_PARAMS.items():
            if lw2 == lw:
                continue
            for p in params2:
                used = GAIN_PARAMS[lw][("kp", "kd", "ki").index(p.field)].fmi_names()[0].partition("[")[0]
                for name in p.fmi_names():
                    other.append(f"    if (law == {LAWS.index(lw)} && {ref[name]} != 0.0) {{\n"
                                 + _fail(f"{name} = %.17g has no effect with law = '{lw}' (it uses {used})",
                                         ref[name]) + "\n    }")
    positive = [f"    if (!({ref[n]} > 0.0)) {{\n" + _fail(f"{n} must be > 0 and finite, got %.17g", ref[n]) + "\n    }"
                for n in ("omega", "zeta", "singular_tol")]
    gains = []
    for k, lw in enumerate(LAWS):
        names = [n for p in GAIN_PARAMS[lw] for n in p.fmi_names()]
        gains.append(f"        if (law == {k}) {{\n" + "\n".join(
            f"            gains[{i // 3}][{i % 3}] = {ref[n]};" for i, n in enumerate(names)) + "\n        }")
    outs = [f"    {ref[f'{b}[{i + 1}]']} = out[{k + i}];" for b, k in (("tau", 0), ("e", 3), ("q_ref", 9))
            for i in range(3)]
    return _fill(_JOINT, {
        "NAME": "JointPidController", "PREFIX": "jpc_", "FLAGS": " ".join(CFLAGS),
        "HELPERS": "static const char *const ELBOWS[] = {"
        + ", ".join(f'"{e}"' for e in ELBOWS) + "};\n",
        "FUNCTIONS": _functions(joint_kernel, "fmu_plant.arm.model_coefficients, fmu_controller.joint_controller: "
                                "tuning_inertia, pid_gains, computed_torque_gains, ArmEquations.ik, reference_rates, "
                                "joint_command; fmu_controller.controller: integral_rate, integrate", "jpc_"),
        "NARM": str(N_ARM), "FRICTION": str(3 + N_INERTIAL), "LAW": law, "OTHER_GAINS": "\n".join(other),
        "ELBOW": elbow,
        "POSITIVE": "\n".join(positive), "NOMINAL": _nominal(ref), "GAINS": "\n".join(gains),
        "M_LOAD_MAX": ref["m_load_max"], "OMEGA": ref["omega"], "ZETA": ref["zeta"],
        "DOWN": str(ELBOWS.index("down")), "PID": str(LAWS.index("pid")), "SINGULAR_TOL": ref["singular_tol"],
        **{k.upper(): _vec(ref, k) for k in ("q", "qd", "p_ref", "v_ref", "a_ref", "tau_max")},
        "INTEGRAL": "{" + ", ".join(f"{ref[f'integral[{i}]']} ? 1.0 : 0.0" for i in (1, 2, 3)) + "}",
        "FEEDFORWARD": ref["feedforward"], "ANTI_WINDUP": ref["anti_windup"], "OUTPUTS": "\n".join(outs)})


# ---------------------------------------------------------------------- the task-space controller of any arm
@dataclass(frozen=True)
class Estimator:
    """The paper's payload estimator in a C task-space controller (a hook of :func:`task_space_c`): its traced
    functions, its state (after the integral's ``M``), its parts of the cache after the nominal model
    (``(macro, size, comment)``), and its C in ``model_setup`` (``setup``, ``reset``), in the sample after the law
    (``sample``), in ``model_do_step`` (``locals``, ``step`` before the integral's advance, ``commit`` after it)
    and in ``model_outputs`` (``outputs``)."""

    functions: tuple
    state: int
    cache: tuple
    setup: str
    reset: str
    sample: str
    locals: str
    step: str
    commit: str
    outputs: str


@dataclass(frozen=True)
class TaskSpaceArm:
    """What the C task-space controller of one arm is made of beside the template (the hooks of
    :func:`task_space_c`): the unit's ``name`` and what the file's first line adds (``about``), the traced
    functions' ``prefix`` and the ``traced`` ones the first line names, the configuration's table ``entries``,
    the traced ``gains``, ``output`` and ``advance`` of the arm's sizes, the ``nominal`` model's functions (before
    them in the file) and their C names (``renames``), the C of the nominal model before the gains are designed
    (``nominal_first``: its checks) and after (``nominal_last``), both filling ``cache + NOMINAL`` as ``output``'s
    trailing arguments after ``singular_tol`` read it, and the payload ``estimator`` (None: the unit refuses
    ``payload_estimation``)."""

    name: str
    about: str
    prefix: str
    traced: str
    origin: str
    entries: tuple
    gains: object
    output: object
    advance: object
    nominal: tuple
    renames: Mapping[str, str]
    nominal_first: str
    nominal_last: str
    estimator: Estimator | None


_TASK_SPACE = r"""/* model.c of @NAME@@ABOUT@.
 * Generated by fmu_controller/cmodel.py; do not edit. The functions @TRACED@ are traced from the
 * Python code they name (one line per floating-point operation, in Python's order); compile with @FLAGS@. */
#include <stdio.h>
#include <string.h>

#include "model.h"

@FUNCTIONS@
/* -------------------------------------------------------------- the configuration, the sample */
@SIZES@
#define GAINS 0                         /* the 3 M gains of @P@gains */
#define NOMINAL (3 * M)                 /* the nominal model: @NOMINAL_PARTS@ */
@CACHE@
#define N_KEY (2 * N + 3 * M)           /* the inputs q, qd, p_ref, v_ref, a_ref */
#define N_OUT (N + 3 * M + 1)           /* tau, e, ed, u, saturated */
@NSTATE@

const size_t model_n_state = N_STATE;
const size_t model_n_cache = MEMO + 1 + N_KEY + N_STATE + N_OUT;

int model_setup(ModelData *m, int reset_state, char *why, size_t size)
{
    double cache[MEMO];
@NOMINAL_FIRST@
@POSITIVE@
    if (!(@SINGULAR_TOL@ > 0.0 && @SINGULAR_TOL@ < 1.0)) {
@FAIL_TOL@
    }
@GAINS_CHECK@
@NOMINAL_LAST@
@ESTIMATOR_SETUP@
    memcpy(m->cache, cache, sizeof cache);
    m->cache[MEMO] = 0.0;                 /* the gains changed: no sample of them yet */
    if (reset_state) {
        memset(m->state, 0, N_STATE * sizeof(double));
@ESTIMATOR_RESET@
    }
    return 0;
}

/* the law at the current inputs and state: tau[N], e[M], ed[M], u[M], saturated.@SAMPLE_MORE@
 * The last successful sample is kept (cache + MEMO) with the inputs and state it was computed at, and given again
 * while they are the same to the bit (the outputs read, then doStep at the same inputs and state: Gauss-Seidel
 * every step); the parameters it reads beside them go through model_setup, which forgets it. */
static int sample(ModelData *m, double out[N_OUT], char *why, size_t size)
{
    const double q[N] = @Q@, qd[N] = @QD@, p_ref[M] = @P_REF@, v_ref[M] = @V_REF@, a_ref[M] = @A_REF@;
    const double tau_max[N] = @TAU_MAX@;
    double *c = m->cache, *memo = m->cache + MEMO, key[N_KEY + N_STATE];
    memcpy(key, q, sizeof q);
    memcpy(key + N, qd, sizeof qd);
    memcpy(key + 2 * N, p_ref, sizeof p_ref);
    memcpy(key + 2 * N + M, v_ref, sizeof v_ref);
    memcpy(key + 2 * N + 2 * M, a_ref, sizeof a_ref);
    memcpy(key + N_KEY, m->state, N_STATE * sizeof(double));
    if (memo[0] == 1.0 && memcmp(memo + 1, key, sizeof key) == 0) {
        memcpy(out, memo + 1 + N_KEY + N_STATE, N_OUT * sizeof(double));
        return 0;
    }
    int rc = @P@output(q, qd, p_ref, v_ref, a_ref, m->state, c + GAINS, @FEEDFORWARD@ ? 1.0 : 0.0, tau_max,
                        @SINGULAR_TOL@, @NOMINAL_ARGS@, out);
@ESTIMATOR_SAMPLE@
    if (rc == 0) {
        memcpy(memo + 1, key, sizeof key);
        memcpy(memo + 1 + N_KEY + N_STATE, out, N_OUT * sizeof(double));
        memo[0] = 1.0;
    }
    if (rc == @SINGULAR@)
        snprintf(why, size, "singular pose q = (@QFMT6@) rad: J is within singular_tol = %.3e of singular",
                 @QARGS@, @SINGULAR_TOL@);
    else if (rc != 0)
        snprintf(why, size, "control law gave non-finite torque at q = (@QFMT17@)", @QARGS@);
    return rc != 0;
}

/* the integral after the sample: the law at the inputs set and the state reached, whether or when the master
 * read it (TaskSpaceControllerCore.advance).@STEP_MORE@ */
int model_do_step(ModelData *m, double t, double h, char *why, size_t size)
{
    double out[N_OUT], z[M];
@ESTIMATOR_LOCALS@
    (void)t;
    if (sample(m, out, why, size))
        return 1;
@ESTIMATOR_STEP@
    if (@P@advance(m->state, out + N, out[N + 3 * M], m->cache + GAINS, @ANTI_WINDUP@ ? 1.0 : 0.0, h,
                    z) != 0) {
        snprintf(why, size, "the integral diverged");
        return 1;
    }
    memcpy(m->state, z, sizeof z);
@ESTIMATOR_COMMIT@
    return 0;
}

int model_outputs(ModelData *m, char *why, size_t size)
{
    double out[N_OUT];
    if (sample(m, out, why, size))
        return 1;
@OUTPUTS@
    return 0;
}
"""
_TASK_SPACE = _TASK_SPACE.replace("@GAINS_CHECK@", _gains_check("@P@gains", "M"))


def _count(ref: Mapping[str, str], base: str) -> int:
    """How many elements ``base[1] .. base[k]`` the unit declares."""
    return sum(1 for name in ref if re.fullmatch(rf"{re.escape(base)}\[\d+\]", name))


def _block(text: str) -> str:
    """``text`` as whole lines for a hook's place in a template (nothing where it is empty)."""
    return text.rstrip("\n") + "\n" if text else ""


def task_space_c(ref: Mapping[str, str], arm: TaskSpaceArm) -> str:
    """The ``model.c`` of the task-space controller of ``arm`` (:func:`paper_task_space`,
    :func:`described_task_space`): one template sized by the unit's declared variables (``ref``: each variable's C
    expression, :func:`_refs`): ``n`` joints (``q[1] .. q[n]``) and ``m`` task axes (``p_ref[1] .. p_ref[m]``),
    checked against the traced law's layout. Raises ``ValueError`` where they differ."""
    n, m = _count(ref, "q"), _count(ref, "p_ref")
    layout = dict(arm.output.layout)
    if (layout["tau"], layout["e"]) != (n, m):
        raise ValueError(f"the traced law of {arm.name} has {layout['tau']} joints and {layout['e']} task axes, its "
                         f"variables {n} and {m}")

    def config_value(fmi: str) -> str:
        """The configuration's value of the Real ``fmi``: ``HUGE_VAL`` where it is the value that stands for
        ``+inf`` (:class:`fmu_common.params.Param` ``infinity``), as :meth:`~fmu_common.params.Param.from_fmi`
        maps it."""
        none = next(e for e in arm.entries if e.field == fmi.partition("[")[0]).infinity
        return ref[fmi] if none is None else f"({ref[fmi]} == {c_double(none)} ? HUGE_VAL : {ref[fmi]})"

    def vec(base: str, size: int, value=lambda s: ref[s]) -> str:
        return "{" + ", ".join(value(f"{base}[{i}]") for i in range(1, size + 1)) + "}"

    positive = []
    for base, size in (("dx_max", m), ("dv_max", m), ("u_max", m), ("tau_max", n)):
        none = next(e for e in arm.entries if e.field == base).infinity
        rule = f" (inf allowed, {none:g}: none)" if none is not None else " and finite"
        for i in range(1, size + 1):
            positive.append(f"    if (!({config_value(f'{base}[{i}]')} > 0.0)) {{\n"
                            + _fail(f"{base}[{i}] must be > 0{rule}, got %.17g", ref[f"{base}[{i}]"]) + "\n    }")
    est = arm.estimator
    if est is None:
        positive.append(f"    if ({ref['payload_estimation']}) {{\n" + _fail(ESTIMATION_NEEDS_ARM) + "\n    }")
    positive += _unsupported(ref, arm.name)
    # the nominal model: output's arguments after singular_tol, in the cache from NOMINAL
    params = [p.name for p in arm.output.params]
    nominal = arm.output.params[params.index("singular_tol") + 1:]
    args, k = [], 0
    for p in nominal:
        args.append(f"c[NOMINAL + {k}]" if p.size == 0 else "c + NOMINAL" if k == 0 else f"c + NOMINAL + {k}")
        k += max(p.size, 1)
    cache, prev = [], f"NOMINAL + {k}"
    for macro, size, comment in (est.cache if est else ()):
        cache.append(f"#define {macro} ({prev})".ljust(40) + f"/* {comment} */")
        prev = f"{macro} + {size}"
    cache.append(f"#define MEMO ({prev})".ljust(40) + "/* the last sample: valid (1.0), its inputs and state, "
                 "its out */")
    outs = [f"    {ref[f'{b}[{i + 1}]']} = out[{k + i}];" for b, k, size in (("tau", 0, n), ("e", n, m),
                                                                              ("u", n + 2 * m, m))
            for i in range(size)]
    if est:
        outs.append(est.outputs.rstrip("\n"))
    outs.append(f"    {ref['torque_limited']} = 0;")
    functions = c_unit((*arm.nominal, arm.gains, arm.output, arm.advance, *(est.functions if est else ())),
                       arm.origin, prefix=arm.prefix, static=True)
    for old, new in arm.renames.items():
        functions = functions.replace(old, new)
    text = _TASK_SPACE
    hooks = {"NOMINAL_FIRST": arm.nominal_first, "NOMINAL_LAST": arm.nominal_last, "OUTPUTS": "\n".join(outs)}
    for key in ("setup", "reset", "sample", "locals", "step", "commit"):
        hooks[f"ESTIMATOR_{key.upper()}"] = getattr(est, key) if est else ""
    for key, value in hooks.items():          # the hooks first (their C has placeholders of its own), each on
        text = text.replace(f"@{key}@\n", _block(value))       # lines of its own, none where it is empty
    return _fill(text, {
        "NAME": arm.name, "ABOUT": arm.about, "TRACED": arm.traced, "FLAGS": " ".join(CFLAGS), "P": arm.prefix,
        "FUNCTIONS": functions, "N": str(n), "M": str(m), "CACHE": "\n".join(cache),
        "NOMINAL_PARTS": ", ".join(f"{p.name} ({max(p.size, 1)})" for p in nominal),
        "SIZES": f"#define N {n}".ljust(40) + "/* joints */\n" + f"#define M {m}".ljust(40) + "/* task axes */",
        "NSTATE": (f"#define N_STATE (M + {est.state})".ljust(40) + "/* the integral z, the payload estimator's "
                   "state */") if est else "#define N_STATE M".ljust(40) + "/* the integral z */",
        "POSITIVE": "\n".join(positive),
        "SINGULAR_TOL": ref["singular_tol"],
        "FAIL_TOL": _fail("singular_tol must be in (0, 1), got %.17g", ref["singular_tol"]),
        "DX": vec("dx_max", m), "DV": vec("dv_max", m, config_value), "UM": vec("u_max", m), "KI": vec("K_I", m),
        "INTEGRAL": vec("integral", m, lambda s: f"{ref[s]} ? 1.0 : 0.0"), "ZETA": ref["zeta_min"],
        "SAMPLE_MORE": "\n * With payload_estimation, tau and saturated with the estimate's torque "
        f"({arm.prefix}payload)."
        if est else "",
        "STEP_MORE": "\n * The estimator closes its sample at the current q, qd and opens the next with the step's "
        "command." if est else "",
        "HAT_MIN": ref["m_load_hat_min"], "HAT0": ref["m_load_hat0"], "HAT_MAX": ref["m_load_hat_max"],
        "ESTIMATION": ref["payload_estimation"], "G": ref.get("nominal.g", ""),
        "BANDWIDTH": ref["estimator_bandwidth"], "REGRESSOR_BANDWIDTH": ref["regressor_bandwidth"],
        "NOMINAL_ARGS": ", ".join(args),
        "Q": vec("q", n), "QD": vec("qd", n), "P_REF": vec("p_ref", m), "V_REF": vec("v_ref", m),
        "A_REF": vec("a_ref", m), "TAU_MAX": vec("tau_max", n), "FEEDFORWARD": ref["feedforward"],
        "SINGULAR": str(law_kernel.STATUS_SINGULAR), "QFMT6": ", ".join(["%.6g"] * n),
        "QFMT17": ", ".join(["%.17g"] * n), "QARGS": ", ".join(f"q[{i}]" for i in range(n)),
        "QDFMT17": ", ".join(["%.17g"] * n), "QDARGS": ", ".join(f"qd[{i}]" for i in range(n)),
        "ANTI_WINDUP": ref["anti_windup"]})


_PAYLOAD_SETUP = r"""
    {   /* the estimator's models (ArmModel of the nominal parameters with m_load 0 and 1 as a mass) and tuning */
        double unit_arm[@NARM@], lam[2];
        for (int k = 0; k < 2; ++k) {
            prm[@M_LOAD@] = (double)k;
            if (arm_coefficients(prm, 1.0, unit_arm) != 0) {
                snprintf(why, size, "the nominal model with %d kg at the tip has coefficients that are not finite", k);
                return 1;
            }
            memcpy(cache + (k == 0 ? BARE : UNIT), unit_arm + @INERTIAL@, @NINERTIAL@ * sizeof(double));
        }
        if (@P@bandwidths(cache + GAINS, @BANDWIDTH@, @REGRESSOR_BANDWIDTH@, lam) != 0) {
            snprintf(why, size, "the estimator's bandwidths are not finite (estimator_bandwidth = %.17g, "
                     "regressor_bandwidth = %.17g)", @BANDWIDTH@, @REGRESSOR_BANDWIDTH@);
            return 1;
        }
        cache[SETTINGS] = lam[0];
        cache[SETTINGS + 1] = lam[1];
        cache[SETTINGS + 2] = @HAT_MIN@;
        cache[SETTINGS + 3] = @HAT_MAX@;
    }"""[1:]

_PAYLOAD_SAMPLE = r"""    if (rc == 0 && @ESTIMATION@) {
        double with[N + 1];
        if (@P@payload(q, out + N + 2 * M, out, m->state[M], @G@, tau_max, c + NOMINAL, with) != 0)
            rc = 2;                       /* not finite */
        else {
            memcpy(out, with, N * sizeof(double));
            out[N + 3 * M] = with[N];
        }
    }"""

_PAYLOAD_STEP = r"""    if (@ESTIMATION@) {
        const double q[N] = @Q@, qd[N] = @QD@, tau_max[N] = @TAU_MAX@;
        if (@P@estimate(m->state + M, q, qd, out, tau_max, h, c + SETTINGS, @NOMINAL_ARGS@,
                        c + BARE, c + UNIT, est) != 0) {
            snprintf(why, size, "the payload estimate is not finite after the sample at q = (@QFMT17@), "
                     "qd = (@QDFMT17@)", @QARGS@, @QDARGS@);
            return 1;
        }
    }"""


def _nominal(ref) -> str:
    """The paper's nominal model's checks and coefficients into cache + NOMINAL (``double prm[]``: its parameters)."""
    prm = "\n".join(f"    prm[{i}] = {ref['nominal.' + n]};" for i, n in enumerate(ARM_FIELDS))
    load = _select(ref["nominal.load_model"], "nominal.load_model", LOAD_MODELS, "load")
    mass = LOAD_MODELS.index("mass")
    return (arm_checks(lambda n: ref["nominal." + n]) + f"\n    double prm[{len(ARM_FIELDS)}];\n"
            + prm + "\n" + load + f"\n    arm_coefficients(prm, load == {mass} ? 1.0 : 0.0, cache + NOMINAL);")


def paper_task_space(ref) -> TaskSpaceArm:
    """The hooks of the paper's arm (TaskSpaceController): the nominal :class:`~fmu_plant.arm.ArmModel`'s packed
    coefficients (:func:`~fmu_plant.kernel.coefficients_function`, its checks and payload model first) and the
    gradient payload estimator (:mod:`fmu_controller.payload_estimator`)."""
    coefficients = coefficients_function()
    model = dict(coefficients.layout)
    inertial = sum(s for name, s in coefficients.layout[:[n for n, _ in coefficients.layout].index("inertial")])
    ni = model["inertial"]
    m_load_hat = ref["m_load_hat"]
    com = [name for name in ref if name.startswith("load_com_hat[")]
    estimator = Estimator(
        functions=(law_kernel.payload_function(), law_kernel.bandwidths_function(), law_kernel.estimate_function()),
        state=STATE_SIZE,
        cache=(("BARE", ni, "the inertial coefficients of the nominal model with 0 kg at the tip"),
               ("UNIT", ni, "... and with 1 kg, a point mass (the estimator's unit payload)"),
               ("SETTINGS", 4, "the estimator's lambda_m, lambda_f, m_min, m_max")),
        setup=_PAYLOAD_SETUP.replace("@NARM@", str(coefficients.n_out)).replace(
            "@M_LOAD@", str(ARM_FIELDS.index("m_load"))).replace("@INERTIAL@", str(inertial)).replace(
            "@NINERTIAL@", str(ni)),
        reset="        m->state[M] = @HAT0@;             /* PayloadEstimator.reset: m_hat0, the rest 0 (no sample "
        "open) */",
        sample=_PAYLOAD_SAMPLE, locals=f"    double est[{STATE_SIZE}];\n    const double *c = m->cache;",
        step=_PAYLOAD_STEP, commit="    if (@ESTIMATION@)\n        memcpy(m->state + M, est, sizeof est);",
        outputs=f"    {m_load_hat} = @ESTIMATION@ ? m->state[M] : 0.0;\n"
        + "\n".join(f"    {ref[name]} = 0.0;" for name in com))
    return TaskSpaceArm(
        name="TaskSpaceController", about="", prefix="tsc_", traced="arm_coefficients and tsc_*",
        origin="fmu_plant.arm.model_coefficients, fmu_controller.controller.axis_design, control_terms, "
        "control_torque, integral_rate and integrate, fmu_controller.payload_estimator: tip_mass_torque, "
        "axis_bandwidth, bandwidths, applied_torque, regressor_terms and gradient_step",
        entries=CONTROLLER_TABLE.entries, gains=law_kernel.gains_function(), output=law_kernel.output_function(),
        advance=law_kernel.advance_function(), nominal=(coefficients,),
        renames={"tsc_coefficients": "arm_coefficients"}, nominal_first=_nominal(ref), nominal_last="",
        estimator=estimator)


def described_task_space(arm: str, ref) -> TaskSpaceArm:
    """The hooks of the arm described by ``fmu_plant/arms/<arm>.toml``: the nominal chain's parameters
    (:func:`~fmu_plant.chain.parameter_names`) and its payload model's flag, checked first and read after the
    gains; no payload estimator (Python refuses ``payload_estimation`` on a chain: the C unit refuses it too)."""
    d = load_description(arm)
    n, m = d.n, d.m
    fields = chain_fields(n)
    prm = "\n".join(f"    cache[NOMINAL + {i}] = {ref['nominal.' + f]};" for i, f in enumerate(fields))
    load = _select(ref["nominal.load_model"], "nominal.load_model", LOAD_MODELS, "load")
    output = law_kernel.output_function(n)
    return TaskSpaceArm(
        name=f"{d.name.capitalize()}Controller",
        about=f" (the task-space controller of fmu_plant/arms/{arm}.toml: {n} joints, {m} task axes)",
        prefix="dsc_", traced="dsc_*",
        origin="fmu_controller.law.axis_design, control_terms, control_torque, integral_rate and "
        f"integrate with fmu_plant.chain.ChainEquations of {n} joints",
        entries=described_controller_table(d).entries, gains=law_kernel.gains_function(m), output=output,
        advance=law_kernel.advance_function(m), nominal=(), renames={},
        nominal_first="\n".join(rule_c(rule, [ref["nominal." + x] for x in rule.names]) for rule in com_rules(n)),
        nominal_last=f"{prm}\n{load}\n    cache[NOMINAL + {len(fields)}] = load == {LOAD_MODELS.index('mass')} ? "
        "1.0 : 0.0;     /* its payload model: 1.0 a point mass, 0.0 its weight only */",
        estimator=None)


def task_space_model_c(index: Mapping[str, int]) -> str:
    """The ``model.c`` of TaskSpaceController (:func:`task_space_c` of :func:`paper_task_space`); ``index`` maps
    each variable's name to its position among the variables of its type (:func:`fmu_common.cfmu.c_variables`)."""
    ref = _refs(TASK_SPACE_VARIABLES, index)
    return task_space_c(ref, paper_task_space(ref))


def described_model_c(index: Mapping[str, int], arm: str) -> str:
    """The ``model.c`` of the task-space controller of the arm described by ``fmu_plant/arms/<arm>.toml``
    (:func:`fmu_controller.controller_unit.described_controller_unit`; :func:`task_space_c` of
    :func:`described_task_space`); ``index`` as :func:`task_space_model_c`'s."""
    ref = _refs(described_controller_unit(arm).variables, index)
    return task_space_c(ref, described_task_space(arm, ref))
