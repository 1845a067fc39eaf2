"""The trajectories' generated C: :meth:`evaluate` of each of :data:`fmu_trajectory.trajectory.TRAJECTORIES`
traced by :mod:`fmu_common.codegen` into a plain C function (:func:`reference_function`, :func:`c_source`).

Imports :mod:`fmu_common` and :mod:`fmu_trajectory.trajectory`.
"""
from __future__ import annotations

from dataclasses import fields

from fmu_common.codegen import TRACE, CArg, CFunction, Trace, TracingError, c_unit, outputs

from .trajectory import TRAJECTORIES

__all__ = ["parameter_names", "reference_function", "c_source"]


def parameter_names(kind: str) -> tuple[str, ...]:
    """The parameters of trajectory ``kind`` in the order of the generated function's ``params`` array."""
    return tuple(f.name for f in fields(TRAJECTORIES[kind]))


def reference_function(kind: str) -> CFunction:
    """Trace ``TRAJECTORIES[kind].evaluate`` into ``<kind>_reference(t, params) -> (p_ref, v_ref, a_ref)``,
    ``params`` the trajectory's fields (:func:`parameter_names`), taken as checked (the trajectory's
    checks of its parameters are not traced). Raises :class:`~fmu_common.codegen.TracingError` if the
    code does something the trace cannot record."""
    cls = TRAJECTORIES[kind]
    names = parameter_names(kind)
    trace = Trace()
    traced = object.__new__(cls)
    for name, value in zip(names, trace.inputs("params", len(names))):
        object.__setattr__(traced, name, value)
    object.__setattr__(traced, "xp", TRACE)
    try:
        values = traced.evaluate(trace.input("t"))
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing {cls.__name__}.evaluate failed: {exc}") from exc
    body, shape = outputs(trace, values)
    return CFunction(f"{kind}_reference", f"the reference at time t ({cls.__module__}.{cls.__qualname__}.evaluate)",
                     (CArg("t"), CArg("params", len(names))), tuple(body), shape,
                     layout=(("p_ref", 3), ("v_ref", 3), ("a_ref", 3)), finite=False)


def c_source(prefix: str = "traj_") -> str:
    """Every trajectory's reference as one plain C translation unit: ``<prefix><kind>_reference``."""
    return c_unit([reference_function(kind) for kind in TRAJECTORIES],
                  ", ".join(f"{cls.__module__}.{cls.__qualname__}.evaluate" for cls in TRAJECTORIES.values()),
                  prefix=prefix)
