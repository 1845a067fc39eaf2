"""A planar chain's functions traced into C by :mod:`fmu_common.codegen`, sized by the chain: the forward dynamics
(:func:`forward_dynamics_function`) and the tip kinematics (:func:`tip_function`) of ``n`` joints, the
parameters an array argument (one C function serves every description of that ``n``).

Imports :mod:`fmu_common` and :mod:`fmu_plant.chain`.
"""
from __future__ import annotations

from fmu_common.codegen import TRACE, CFunction, Param, Trace, TracingError, c_unit, outputs

from .chain import ChainEquations, parameter_names

__all__ = ["traced_chain", "forward_dynamics_function", "tip_function", "c_source"]


def traced_chain(n: int, trace: Trace) -> ChainEquations:
    """A bare :class:`~fmu_plant.chain.ChainEquations` of ``n`` joints whose coefficients are the traced C array
    ``params`` (:func:`~fmu_plant.chain.parameter_names` order) and the flag ``mass`` (1.0: the payload is a point
    mass, 0.0: its weight only), evaluated with :data:`~fmu_common.codegen.TRACE`."""
    names = parameter_names(n)
    traced = object.__new__(ChainEquations)
    traced.set_coefficients(TRACE, dict(zip(names, trace.inputs("params", len(names)))), n, trace.flag("mass"))
    return traced


def _params(n: int) -> tuple[Param, ...]:
    return Param("params", len(parameter_names(n))), Param("mass")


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
                     (Param("q", n), Param("qd", n), Param("tau", n), *_params(n)), tuple(body), shape,
                     layout=(("qdd", n),))


def tip_function(n: int) -> CFunction:
    """Trace :meth:`~fmu_plant.chain.ChainEquations.tip` of ``n`` joints into ``tip(x, params, mass)``:
    ``((x, z), (vx, vz))`` at the state ``x = (q_1 .. q_n, qd_1 .. qd_n)``."""
    trace = Trace()
    try:
        values = traced_chain(n, trace).tip(*trace.inputs("x", 2 * n))
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing the {n}-joint chain's tip kinematics failed: {exc}") from exc
    body, shape = outputs(trace, values)
    return CFunction("tip", "((x, z), (vx, vz)) (fmu_plant.chain.ChainEquations.tip)",
                     (Param("x", 2 * n), *_params(n)), tuple(body), shape, layout=(("p", 2), ("v", 2)))


def c_source(n: int, prefix: str = "chain_") -> str:
    """The ``n``-joint chain's traced functions as one plain C translation unit (:func:`fmu_common.codegen.c_unit`):
    ``<prefix>forward_dynamics`` and ``<prefix>tip``."""
    return c_unit((forward_dynamics_function(n), tip_function(n)),
                  "fmu_plant.chain.ChainEquations.forward_dynamics and tip", prefix=prefix)
