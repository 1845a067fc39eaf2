"""The joint-space controllers' generated C: their gains from the configuration, the law of one sample (PID or
computed torque, with the inverse kinematics of the reference) and the integrators' sample, traced by
:mod:`fmu_common.codegen` into plain C (:func:`c_source`).

Imports :mod:`fmu_common`, :mod:`fmu_plant` and the controller's modules.
"""
from __future__ import annotations

from fmu_common.codegen import TRACE, CArg, CFunction, Trace, TracingError, c_unit, outputs
from fmu_plant.arm import COEFFICIENT_PARAMS, ArmModel, exceeds, model_coefficients
from fmu_plant.kernel import MODEL_PARAMS, traced_model

from .controller import INPUTS
from .law import integral_rate, integrate
from .joint_controller import (WORKSPACE, computed_torque_gains, joint_command, pid_gains, reference_rates,
                               tuning_inertia)

__all__ = ["gains_function", "output_function", "advance_function", "c_source", "STATUS_SINGULAR",
           "STATUS_REFERENCE", "STATUS_UNREACHABLE", "STATUS_UNTUNABLE"]

STATUS_SINGULAR = 3       # output: the measured pose is within singular_tol of a singular Jacobian
STATUS_REFERENCE = 4      # output: the reference lies on the waist axis or its pose is singular
STATUS_UNREACHABLE = 5    # output: the reference is out of the arm's reach
STATUS_UNTUNABLE = 3      # gains: the PID's tuning workspace has no reachable point (or one on the waist axis: 4)
N = ArmModel.n            # the paper's arm's joints (the joint-space laws are its)


def _traced_arm(trace: Trace, values: dict, m_load):
    """A traced ArmModel of the parameters ``values`` with ``m_load`` as a point mass at the tip."""
    arm = object.__new__(ArmModel)
    arm.__dict__.update(model_coefficients(TRACE, {**values, "m_load": m_load}, True))
    arm.xp = TRACE
    arm._pack()
    return arm


def gains_function(points=WORKSPACE) -> CFunction:
    """Trace :meth:`~fmu_controller.joint_controller.JointControllerConfig.gains` into ``gains(nominal,
    m_load_max, omega, zeta, elbow_down, pid, kp, kd, ki) -> (kp, kd, ki)``: ``nominal`` the nominal arm's
    :data:`fmu_plant.arm.COEFFICIENT_PARAMS`, ``elbow_down`` and ``pid`` flags (not 0: the elbow-down branch,
    the PID law, else computed torque), ``kp, kd, ki`` the FMI gains of the law (0: tuned); the PID is tuned
    on ``points`` (:func:`~fmu_controller.joint_controller.tune_pid`)."""
    trace = Trace()
    values = dict(zip(COEFFICIENT_PARAMS, trace.inputs("nominal", len(COEFFICIENT_PARAMS))))
    omega, zeta, m_max = trace.input("omega"), trace.input("zeta"), trace.input("m_load_max")
    pid = trace.flag("pid")
    *worst, on_axis, reachable = tuning_inertia(TRACE, lambda m: _traced_arm(trace, values, m), m_max, points,
                                                trace.flag("elbow_down"))
    auto = TRACE.select((pid,), (lambda: sum(pid_gains(worst, omega, zeta), ()),),
                        lambda: sum(computed_torque_gains(omega, zeta), ()))
    given = [g for name in ("kp", "kd", "ki") for g in trace.inputs(name, N)]
    gains = tuple(TRACE.where(g != 0.0, g, a) for g, a in zip(given, auto))
    status = ((f"{(pid & on_axis).ref}", STATUS_UNTUNABLE + 1, "a tuning point on the waist axis"),
              (f"{(pid & ~reachable).ref}", STATUS_UNTUNABLE, "no tuning point reachable"))
    body, shape = outputs(trace, gains)
    params = (CArg("nominal", len(COEFFICIENT_PARAMS)), CArg("m_load_max"), CArg("omega"), CArg("zeta"),
              CArg("elbow_down"), CArg("pid"), CArg("kp", N), CArg("kd", N), CArg("ki", N))
    return CFunction("gains", "the joint gains (fmu_controller.joint_controller.JointControllerConfig.gains)",
                     params, tuple(body), shape, layout=(("kp", N), ("kd", N), ("ki", N)), status=status)


def output_function(model: type = ArmModel) -> CFunction:
    """Trace :meth:`~fmu_controller.joint_controller.JointControllerCore.evaluate` into ``output(q, qd, p_ref,
    v_ref, a_ref, z, gains, pid, feedforward, integral, elbow_down, tau_max, singular_tol, geometry, inertial,
    friction) -> (tau, e, ed, q_ref, e_q, saturated)``: the measured pose's check (status
    :data:`STATUS_SINGULAR`), the reference's inverse kinematics (:data:`STATUS_REFERENCE`,
    :data:`STATUS_UNREACHABLE`) and its rates, the law (``pid`` a flag: else computed torque), the task errors
    and the saturation flag. ``gains``: ``kp, kd, ki`` of the joints (:func:`gains_function`); ``integral``
    ``n`` flags; the packed coefficients the nominal model's (``n`` joints, ``m`` task axes)."""
    trace = Trace()
    n, m_task = model.n, model.m
    sizes = dict(zip((*INPUTS, "z"), (n, n, m_task, m_task, m_task, n)))
    try:
        m = traced_model(model, trace)
        q, qd, p_ref, v_ref, a_ref, z = (trace.inputs(name, sizes[name]) for name in (*INPUTS, "z"))
        g = trace.inputs("gains", 3 * n)
        tol = trace.input("singular_tol")
        S = m.shape(*q)
        singular = m.is_singular(S, tol)
        *q_ref, on_axis, unreachable, _, _ = m.ik(*p_ref, trace.flag("elbow_down"))
        q_ref = tuple(q_ref)
        S_ref = m.shape(*q_ref)
        ref_singular = m.is_singular(S_ref, tol)
        qd_ref, qdd_ref = reference_rates(m, S_ref, v_ref, a_ref)
        tau, e_q, _ = joint_command(m, trace.flag("pid"), trace.flag("feedforward"),
                                    tuple(trace.flag(f"integral[{i}]") for i in range(n)),
                                    (g[:n], g[n:2 * n], g[2 * n:]), q, qd, S, q_ref, qd_ref, qdd_ref, z)
        k = m.kinematics(S, *qd)
        e = tuple(a - b for a, b in zip(k[:m_task], p_ref))
        ed = tuple(a - b for a, b in zip(k[m_task:2 * m_task], v_ref))
        saturated = exceeds(tau, trace.inputs("tau_max", n))
    except (TypeError, AttributeError, ValueError, TracingError) as exc:
        raise TracingError(f"tracing {model.__name__}'s joint-space law failed: {exc}") from exc
    body, shape = outputs(trace, (*tau, *e, *ed, *q_ref, *e_q, saturated))
    params = (*(CArg(name, sizes[name]) for name in (*INPUTS, "z")), CArg("gains", 3 * n), CArg("pid"),
              CArg("feedforward"), CArg("integral", n), CArg("elbow_down"), CArg("tau_max", n),
              CArg("singular_tol"),
              *(MODEL_PARAMS[name] for name in ("geometry", "inertial", "friction")))
    status = ((singular.ref, STATUS_SINGULAR, "a singular pose"),
              (on_axis.ref, STATUS_REFERENCE, "the reference on the waist axis"),
              (unreachable.ref, STATUS_UNREACHABLE, "the reference out of reach"),
              (ref_singular.ref, STATUS_REFERENCE, "the reference at a singular pose"))
    return CFunction("output", "the joint-space law at one sample (fmu_controller.joint_controller."
                     "JointControllerCore.evaluate)", params, tuple(body), shape,
                     layout=(("tau", n), ("e", m_task), ("ed", m_task), ("q_ref", n), ("e_q", n), ("saturated", 1)),
                     status=status)


def advance_function() -> CFunction:
    """Trace the integrators' sample (:meth:`~fmu_controller.controller.SampledIntegrator.advance`) into
    ``advance(z, e_q, saturated, integral, anti_windup, h) -> z``: joint ``i`` integrates where ``integral[i]``
    is not 0, held while ``anti_windup`` and ``saturated`` (the last :func:`output_function`'s)."""
    trace = Trace()
    integrating = tuple(trace.flag(f"integral[{i}]") for i in range(N))
    rate = integral_rate(TRACE, trace.inputs("e_q", N), integrating,
                         trace.flag("anti_windup") & trace.flag("saturated"))
    body, shape = outputs(trace, integrate(trace.inputs("z", N), trace.input("h"), rate))
    params = (CArg("z", N), CArg("e_q", N), CArg("saturated"), CArg("integral", N), CArg("anti_windup"),
              CArg("h"))
    return CFunction("advance", "the integral after a sample of h (fmu_controller.controller.SampledIntegrator"
                     ".advance)", params, tuple(body), shape, layout=(("z", N),))


def c_source(prefix: str = "jpc_") -> str:
    """The joint-space controllers' traced functions as one plain C translation unit: ``<prefix>gains``,
    ``<prefix>output`` and ``<prefix>advance``."""
    return c_unit((gains_function(), output_function(), advance_function()),
                  "fmu_controller.joint_controller: tuning_inertia, pid_gains, computed_torque_gains, ArmEquations.ik, "
                  "reference_rates, joint_command; fmu_controller.controller: integral_rate, integrate", prefix=prefix)
