r"""The plant's compiled functions, traced from its Python equations by :mod:`fmu_common.codegen`: the RK4
step and the tip kinematics of any model that says how it is traced (its ``kernels``:
:class:`~fmu_plant.arm.ArmKernels`, :class:`~fmu_plant.chain.ChainKernels`; :func:`step_source`,
:func:`model_tip_source`, :func:`compiled_step`, :func:`compiled_tip`) as CPython modules, those of the paper's arm
(:func:`rk4_source`, :func:`tip_source`) and its plain C (:func:`c_source`).

Imports :mod:`fmu_common` and the plant's modules.
"""
from __future__ import annotations

from fmu_common.codegen import (TRACE, CArg, CFunction, KernelBuildError, KernelSource, Loaded, Trace, TracingError,
                                c_unit, compiled, generate, operand, outputs, shipped_files)

from .arm import MODEL_PARAMS, N_GEOMETRY, N_INERTIAL, ArmKernels, ArmModel, traced_model
from .integration import capture, rk4_sizes, rk4_substep

__all__ = ["MODEL_PARAMS", "KERNELS", "traced_model", "rk4_function", "tip_function", "rk4_source", "tip_source",
           "step_function", "step_source", "model_tip_function", "model_tip_source", "saturate_function",
           "coefficients_function", "grip_function", "c_source", "compiled_step", "compiled_tip", "KernelBuildError",
           "shipped_files"]

N, M = ArmModel.n, ArmModel.m                   # the paper arm's joints and task coordinates


def rk4_c_function(n: int, dynamics, params: tuple, what: str) -> CFunction:
    """Trace one RK4 step of ``n`` joints into ``rk4_step(x, tau, dt, substeps, *params)``: the state after ``dt``
    (``2 n`` floats). ``dynamics(trace)`` gives the traced forward dynamics (a ``joint_acceleration``) whose
    coefficients are the C arguments ``params`` (:class:`~fmu_common.codegen.CArg`); ``what`` names it in errors.

    The sizes (:func:`~fmu_plant.integration.rk4_sizes`) and the model's constant terms are evaluated once, then the
    traced :func:`~fmu_plant.integration.rk4_substep` once per sub-step (the loop over the sub-steps is the only
    control flow written here). Raises :class:`TracingError` if the code does something the trace cannot record.
    """
    trace = Trace()
    size = 2 * n
    try:
        steps = rk4_sizes(trace.input("dt"), trace.input("nd"))     # once, before the loop
        fd = dynamics(trace)
        n_pre = len(trace.lines)                                    # the sizes and the model's constants
        state = tuple(trace.input(f"s{i}") for i in range(size))
        out = rk4_substep(fd, state, trace.inputs("tau", n), *steps)
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing {what}'s RK4 step failed: {exc}") from exc
    refs = [operand(v) for v in out]
    if len(refs) != size or None in refs:
        raise TracingError(f"the traced sub-step returned {out!r}, not {size} numbers")
    substep = trace.lines[n_pre:] + [f"const double o{i} = {r};" for i, r in enumerate(refs)]
    substep += [f"s{i} = o{i};" for i in range(size)]
    body = ("const double nd = (double)substeps;", *trace.lines[:n_pre],
            "double " + ", ".join(f"s{i} = x[{i}]" for i in range(size)) + ";",
            "for (long i = 0; i < substeps; ++i) {", *(f"    {line}" for line in substep), "}",
            *(f"out[{i}] = s{i};" for i in range(size)))
    head = (CArg("x", size, ints=True), CArg("tau", n, ints=True), CArg("dt"), CArg("substeps", count=True))
    return CFunction("rk4_step", "the state after dt (fmu_plant.integration.rk4_step)", (*head, *params), body, size,
                     layout=(("q", n), ("qd", n)))


def step_function(kernels) -> CFunction:
    """Trace one RK4 step of the model ``kernels`` says how to trace (a model's ``kernels``) into
    ``rk4_step(x, tau, dt, substeps, *kernels.step_params)``: the state after ``dt`` (``2 n`` floats), by
    :func:`rk4_c_function` of its traced ``joint_acceleration``."""
    return rk4_c_function(kernels.n, lambda trace: kernels.traced(trace).joint_acceleration, kernels.step_params,
                          kernels.name)


def step_source(kernels) -> KernelSource:
    """The CPython module of :func:`step_function` (``rk4_step(x, tau, dt, substeps, *coefficients)``)."""
    return generate(step_function(kernels), f"{kernels.prefix}rk4_", "fmu_plant.integration.rk4_sizes, "
                    f"fmu_plant.integration.rk4_substep and {kernels.origin}.joint_acceleration")


def model_tip_function(kernels) -> CFunction:
    r"""Trace the tip kinematics (``tip``) of the model ``kernels`` says how to trace into ``tip(x,
    *kernels.tip_params) -> (p, v)``: the tip position :math:`p(q)` and velocity :math:`J(q) \dot q` (``m`` each)
    at the state ``x = (q_1 .. q_n, qd_1 .. qd_n)``. Raises :class:`TracingError` if the code does something the
    trace cannot record."""
    trace = Trace()
    n, task = kernels.n, kernels.task
    try:
        values = kernels.traced(trace).tip(*trace.inputs("x", 2 * n))
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing {kernels.name}'s tip kinematics failed: {exc}") from exc
    body, shape = outputs(trace, values)
    doc = f"(({', '.join(task)}), ({', '.join('v' + a for a in task)})) ({kernels.equations}.tip)"
    return CFunction("tip", doc, (CArg("x", 2 * n), *kernels.tip_params), tuple(body), shape,
                     layout=(("p", len(task)), ("v", len(task))))


def model_tip_source(kernels) -> KernelSource:
    """The CPython module of :func:`model_tip_function` (``tip(x, *coefficients)``)."""
    return generate(model_tip_function(kernels), f"{kernels.prefix}tip_", f"{kernels.origin}.tip")


def rk4_function(model: type = ArmModel) -> CFunction:
    """Trace one RK4 step of ``model``'s dynamics (:class:`~fmu_plant.arm.ArmModel` or a subclass) into
    ``rk4_step(x, tau, dt, substeps, inertial, friction)``: the state after ``dt`` (6 floats)
    (:func:`step_function` of its :class:`~fmu_plant.arm.ArmKernels`)."""
    return step_function(ArmKernels(model))


def rk4_source(model: type = ArmModel) -> KernelSource:
    """The CPython module of :func:`rk4_function` (``rk4_step(x, tau, dt, substeps, inertial, friction)``)."""
    return step_source(ArmKernels(model))


def tip_function(model: type = ArmModel) -> CFunction:
    r"""Trace ``model``'s tip kinematics (:meth:`~fmu_plant.arm.ArmEquations.tip` of
    :class:`~fmu_plant.arm.ArmModel` or a subclass) into ``tip(x, geometry) -> ((x, y, z), (vx, vy, vz))``
    (:func:`model_tip_function` of its :class:`~fmu_plant.arm.ArmKernels`)."""
    return model_tip_function(ArmKernels(model))


def tip_source(model: type = ArmModel) -> KernelSource:
    """The CPython module of :func:`tip_function` (``tip(x, geometry)``)."""
    return model_tip_source(ArmKernels(model))


def saturate_function() -> CFunction:
    """Trace :meth:`~fmu_plant.arm.ArmEquations.saturate` into ``saturate(tau, tau_max)``: the torque the
    actuators deliver (3 floats, :data:`fmu_common.codegen.TRACE`'s clip, Python's to the bit)."""
    trace = Trace()
    traced = traced_model(ArmModel, trace)
    traced.tau_max = trace.inputs("tau_max", N)
    body, shape = outputs(trace, traced.saturate(trace.inputs("tau", N)))
    return CFunction("saturate", "the applied torque (fmu_plant.arm.ArmEquations.saturate)",
                     (CArg("tau", N), CArg("tau_max", N)), tuple(body), shape, layout=(("tau", N),))


def coefficients_function() -> CFunction:
    """Trace :class:`~fmu_plant.arm.ArmModel`'s constructor (:func:`fmu_plant.arm.model_coefficients`) into
    ``coefficients(params, mass)``: the packed ``geometry`` (3), ``inertial`` and ``friction`` (3) of
    the arm whose :data:`fmu_plant.arm.COEFFICIENT_PARAMS` are ``params``; ``mass`` is 1.0 for the
    payload model ``mass``, 0.0 for ``weight``. The parameters are taken as checked (:class:`ArmParams`' checks
    are not traced)."""
    from .arm import COEFFICIENT_PARAMS, model_coefficients

    trace = Trace()
    values = dict(zip(COEFFICIENT_PARAMS, trace.inputs("params", len(COEFFICIENT_PARAMS))))
    traced = object.__new__(ArmModel)
    traced.__dict__.update(model_coefficients(TRACE, values, trace.flag("mass")))
    traced.xp = TRACE
    traced._pack()
    body, shape = outputs(trace, (*traced.geometry, *traced.inertial, *traced.friction))
    return CFunction("coefficients", "the model's packed coefficients (fmu_plant.arm.model_coefficients)",
                     (CArg("params", len(COEFFICIENT_PARAMS)), CArg("mass")), tuple(body), shape,
                     layout=(("geometry", N_GEOMETRY), ("inertial", N_INERTIAL), ("friction", N)))


def grip_function() -> CFunction:
    """Trace :func:`fmu_plant.integration.capture` into ``grip(x, closed, command, empty, inertial)``: the state
    (6 floats) and the gripper (1.0 closed, 0.0 open) after the command, ``empty`` and ``inertial`` the inertial
    coefficients of the arm without and with its payload."""
    trace = Trace()
    empty, loaded = traced_model(ArmModel, trace, "empty"), traced_model(ArmModel, trace)
    x, closed = capture(empty, loaded, trace.inputs("x", 2 * N), trace.input("closed"), trace.input("command"), TRACE)
    body, shape = outputs(trace, (*x, closed))
    return CFunction("grip", "the state and the gripper after a command (fmu_plant.integration.capture)",
                     (CArg("x", 2 * N), CArg("closed"), CArg("command"), CArg("empty", N_INERTIAL),
                      MODEL_PARAMS["inertial"]), tuple(body), shape, layout=(("x", 2 * N), ("closed", 1)))


def c_source(prefix: str = "arm_") -> str:
    """The plant's traced functions as one plain C translation unit (:func:`fmu_common.codegen.c_unit`):
    ``<prefix>rk4_step``, ``<prefix>tip``, ``<prefix>saturate`` and ``<prefix>coefficients``."""
    return c_unit((rk4_function(), tip_function(), saturate_function(), coefficients_function()),
                  "fmu_plant.integration.rk4_step, fmu_plant.arm.ArmEquations.tip and saturate, fmu_plant.arm."
                  "model_coefficients", prefix=prefix)


def compiled_step(kernels=ArmModel.kernels) -> Loaded:
    """This process's compiled RK4 step of the model ``kernels`` says how to trace (a model's ``kernels``;
    default: :class:`~fmu_plant.arm.ArmModel`'s) (:func:`fmu_common.codegen.compiled`)."""
    return compiled(step_source, kernels)


def compiled_tip(kernels=ArmModel.kernels) -> Loaded:
    """This process's compiled tip kinematics of the model ``kernels`` says how to trace (default:
    :class:`~fmu_plant.arm.ArmModel`'s) (:func:`fmu_common.codegen.compiled`)."""
    return compiled(model_tip_source, kernels)


KERNELS = (rk4_source, tip_source)     # what an FMU of the plant ships (arm_app/build.py)
