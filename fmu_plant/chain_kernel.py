"""A planar chain's functions traced into C by :mod:`fmu_common.codegen`, sized by the chain: the forward dynamics
(:func:`forward_dynamics_function`), the tip kinematics (:func:`tip_function`), and the plant's RK4 step, saturation
and gripper (:func:`rk4_function`, :func:`saturate_function`, :func:`grip_function`) of ``n`` joints, the
parameters an array argument (one C function serves every description of that ``n``).

Imports :mod:`fmu_common` and the plant's modules.
"""
from __future__ import annotations

from fmu_common.codegen import TRACE, CArg, CFunction, KernelSource, Loaded, Trace, TracingError, c_unit, outputs

from .chain import ChainEquations, ChainKernels, chain_params, parameter_names, traced_chain
from .integration import capture
from .kernel import compiled_step as compiled_model_step, compiled_tip as compiled_model_tip
from .kernel import model_tip_function, model_tip_source, step_function, step_source

__all__ = ["traced_chain", "forward_dynamics_function", "tip_function", "rk4_function", "saturate_function",
           "grip_function", "c_source", "rk4_source", "tip_source", "compiled_step", "compiled_tip", "kernels"]


def forward_dynamics_function(n: int) -> CFunction:
    """Trace :meth:`~fmu_plant.chain.ChainEquations.forward_dynamics` of ``n`` joints into
    ``forward_dynamics(q, qd, tau, params, mass) -> qdd`` (``n`` floats each). Raises :class:`TracingError`
    if the equations do something the trace cannot record."""
    trace = Trace()
    try:
        chain = traced_chain(n, trace)
        qdd = chain.forward_dynamics(trace.inputs("q", n), trace.inputs("qd", n), trace.inputs("tau", n))
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing the {n}-joint chain's forward dynamics failed: {exc}") from exc
    body, shape = outputs(trace, qdd)
    return CFunction("forward_dynamics", "qdd (fmu_plant.chain.ChainEquations.forward_dynamics)",
                     (CArg("q", n), CArg("qd", n), CArg("tau", n), *chain_params(n)), tuple(body), shape,
                     layout=(("qdd", n),))


def tip_function(n: int) -> CFunction:
    """Trace :meth:`~fmu_plant.chain.ChainEquations.tip` of ``n`` joints into ``tip(x, params, mass)``:
    ``((x, z), (vx, vz))`` at the state ``x = (q_1 .. q_n, qd_1 .. qd_n)`` (:func:`fmu_plant.kernel.model_tip_function`
    of :class:`~fmu_plant.chain.ChainKernels`)."""
    return model_tip_function(ChainKernels(n))


def rk4_function(n: int) -> CFunction:
    """Trace the plant's RK4 step of the ``n``-joint chain (:func:`fmu_plant.kernel.step_function` of
    :class:`~fmu_plant.chain.ChainKernels`: :meth:`~fmu_plant.chain.ChainEquations.joint_acceleration`) into
    ``rk4_step(x, tau, dt, substeps, params, mass)``: the state after ``dt`` (``2 n`` floats)."""
    return step_function(ChainKernels(n))


def saturate_function(n: int) -> CFunction:
    """Trace :meth:`~fmu_plant.chain.ChainEquations.saturate` into ``saturate(tau, tau_max)``: the torque the
    actuators deliver (``n`` floats)."""
    trace = Trace()
    traced = object.__new__(ChainEquations)
    traced.xp, traced.tau_max = TRACE, trace.inputs("tau_max", n)
    body, shape = outputs(trace, ChainEquations.saturate(traced, trace.inputs("tau", n)))
    return CFunction("saturate", "the applied torque (fmu_plant.chain.ChainEquations.saturate)",
                     (CArg("tau", n), CArg("tau_max", n)), tuple(body), shape, layout=(("tau", n),))


def grip_function(n: int) -> CFunction:
    """Trace :func:`fmu_plant.integration.capture` of the ``n``-joint chain into
    ``grip(x, closed, command, empty, params, mass)``: the state (``2 n`` floats) and the gripper (1.0 closed, 0.0
    open) after the command, ``empty`` and ``params`` the parameters of the chain without and with its payload."""
    trace = Trace()
    empty, loaded = traced_chain(n, trace, "empty"), traced_chain(n, trace)
    x, closed = capture(empty, loaded, trace.inputs("x", 2 * n), trace.input("closed"), trace.input("command"),
                        TRACE)
    body, shape = outputs(trace, (*x, closed))
    size = len(parameter_names(n))
    return CFunction("grip", "the state and the gripper after a command (fmu_plant.integration.capture)",
                     (CArg("x", 2 * n), CArg("closed"), CArg("command"), CArg("empty", size), *chain_params(n)),
                     tuple(body), shape, layout=(("x", 2 * n), ("closed", 1)))


def c_source(n: int, prefix: str = "chain_") -> str:
    """The ``n``-joint chain's traced functions as one plain C translation unit (:func:`fmu_common.codegen.c_unit`):
    ``<prefix>forward_dynamics`` and ``<prefix>tip``."""
    return c_unit((forward_dynamics_function(n), tip_function(n)),
                  "fmu_plant.chain.ChainEquations.forward_dynamics and tip", prefix=prefix)


def rk4_source(n: int) -> KernelSource:
    """The CPython module of :func:`rk4_function` (``rk4_step(x, tau, dt, substeps, params, mass)``)."""
    return step_source(ChainKernels(n))


def tip_source(n: int) -> KernelSource:
    """The CPython module of :func:`tip_function` (``tip(x, params, mass)``)."""
    return model_tip_source(ChainKernels(n))


def compiled_step(n: int) -> Loaded:
    """This process's compiled RK4 step of the ``n``-joint chain (:func:`fmu_plant.kernel.compiled_step`)."""
    return compiled_model_step(ChainKernels(n))


def compiled_tip(n: int) -> Loaded:
    """This process's compiled tip kinematics of the ``n``-joint chain (:func:`fmu_plant.kernel.compiled_tip`)."""
    return compiled_model_tip(ChainKernels(n))


def kernels(n: int) -> tuple:
    """What the plant FMU of an ``n``-joint chain ships (``arm_app/build.py``): callables without arguments."""
    return (lambda: rk4_source(n)), (lambda: tip_source(n))
