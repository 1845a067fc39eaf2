r"""The task-space control law's equations, written once over an array namespace: the LQR design of a double
integrator per task axis (eq. 11, :func:`lqr_gains`, :func:`axis_design`), the law of eqs. (13) and (7)
(:func:`control_law` of a nominal model with the interface :data:`TASK_MODEL`), its integral action and
anti-windup (:func:`integral_rate`, :func:`integrate`). One case (floats) or a batch (arrays); the compiled law
(:mod:`fmu_controller.law_kernel`) is traced from them. The law and its sign convention: ``docs/model.md``.

Imports: :mod:`fmu_common.bounds`, :mod:`fmu_common.xp`, :mod:`fmu_plant.arm` (``exceeds``), numpy (scipy in
:func:`lqr_gains_riccati`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fmu_common.bounds import POSITIVE
from fmu_common.xp import MATH, ArrayNamespace
from fmu_plant.arm import exceeds

__all__ = ["TASK_MODEL", "lqr_design", "lqr_gains", "lqr_gains_riccati", "integral_gain_rule", "axis_design",
           "closed_loop_poles", "AxisGains", "ControlOutput", "control_terms", "control_torque", "control_law",
           "integral_rate", "integrate"]


TASK_MODEL = ("n", "m", "tau_max", "xp", "pose", "task_kinematics", "task_singular", "check_task_pose",
              "task_solve", "task_torque", "task_gravity")
r"""What the law reads of its nominal model (:class:`fmu_plant.arm.ArmEquations` and
:class:`fmu_plant.chain.ChainEquations` provide it): ``n`` joints, ``m`` task coordinates, the torque limits
``tau_max`` (``n``), the array namespace ``xp``; ``pose(q) -> P`` (the pose's trigonometry, evaluated once),
``task_kinematics(P, qd) -> (p, J qd, Jdot qd)`` (``m`` each), ``task_singular(P, tol)`` and
``check_task_pose(q, P, tol)`` (one case raises, a batch flags), ``task_solve(P, x)`` :math:`= J^{-1} x`,
``task_torque(q, qd, P, a)`` :math:`= M(q) a + h(q, \dot q)` with :math:`h = C \dot q + g + V \dot q`, and
``task_gravity(q, P)`` :math:`= g(q)`."""


def _positive(name: str, v: float, allow_inf: bool = False) -> float:
    return (_POSITIVE_OR_INF if allow_inf else POSITIVE).check(name, v)


_POSITIVE_OR_INF = replace(POSITIVE, allow_inf=True)


def lqr_design(xp: ArrayNamespace, dx_max, dv_max, u_max) -> tuple:
    """The arithmetic of :func:`lqr_gains` for checked weights (``dv_max`` may be ``inf``), against ``xp``."""
    q = dx_max ** -2
    qv = xp.where(xp.isinf(dv_max), 0.0, dv_max ** -2)
    p = u_max ** -2
    r = xp.sqrt(q / p)
    return -r, -xp.sqrt(2.0 * r + qv / p)


def lqr_gains(dx_max: float, dv_max: float, u_max: float) -> tuple[float, float]:
    r"""Closed-form infinite-horizon LQR gains of a double integrator, eq. (11).

    Minimises :math:`\int q\,\Delta x^2 + q_v\,\Delta\dot x^2 + p\,u^2\,dt` with
    Bryson's rule :math:`q = \Delta x_{max}^{-2}`, :math:`q_v = \Delta\dot x_{max}^{-2}`,
    :math:`p = u_{max}^{-2}`.

    Returns
    -------
    g_pos, g_vel : float
        :math:`g_i = -\sqrt{q/p}` and :math:`g_{i+n} = -\sqrt{2\sqrt{q/p} + q_v/p}`,
        so that :math:`u = g_i \Delta x + g_{i+n} \Delta\dot x`.
    """
    return lqr_design(MATH, _positive("dx_max", dx_max), _positive("dv_max", dv_max, allow_inf=True),
                      _positive("u_max", u_max))


def lqr_gains_riccati(dx_max: float, dv_max: float, u_max: float) -> tuple[float, float]:
    """The same gains from :func:`scipy.linalg.solve_continuous_are` (a numerical reference)."""
    from scipy.linalg import solve_continuous_are

    q = _positive("dx_max", dx_max) ** -2
    qv = 0.0 if math.isinf(_positive("dv_max", dv_max, allow_inf=True)) else dv_max ** -2
    p = _positive("u_max", u_max) ** -2
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    P = solve_continuous_are(A, B, np.diag([q, qv]), np.array([[p]]))
    K = (B.T @ P) / p
    return -float(K[0, 0]), -float(K[0, 1])


def integral_gain_rule(g_pos: float, g_vel: float) -> float:
    r"""The paper's rule :math:`K_i = g_i^2 / (5 g_{i+n})` (``T_i = 5 T_D``); negative."""
    return g_pos * g_pos / (5.0 * g_vel)


def axis_design(xp: ArrayNamespace, dx_max, dv_max, u_max, zeta_min, integral, k_given, K_I) -> tuple:
    r"""One axis' gains from checked weights, against ``xp``:
    ``(g_pos, g_vel, k, K_I, degenerate, unstable, destabilising)``.

    The LQR gains (:func:`lqr_design`), the velocity gain raised to the damping floor ``zeta_min``
    where it is > 0, ``k`` the integral gain (``K_I`` where ``k_given``, else
    :func:`integral_gain_rule`), the applied ``K_I`` (``k`` where ``integral``, else 0); whether the
    design is degenerate (``g_pos`` or ``g_vel`` not finite or not < 0: weights :math:`1/x^2` that leave
    the floating-point range, e.g. ``dx_max = 1e300`` gives no position feedback), and where
    ``integral`` or ``k_given``: whether ``k`` is not a stable gain (not finite or >= 0) and
    whether it destabilises the loop (Routh-Hurwitz: :math:`-k \ge g_{pos} g_{vel}`).
    """
    g1, g2 = lqr_design(xp, dx_max, dv_max, u_max)
    g2 = xp.where(zeta_min > 0.0, xp.minimum(g2, -2.0 * zeta_min * xp.sqrt(-g1)), g2)
    degenerate = (g1 >= 0.0) | (g2 >= 0.0) | (g1 - g1 != 0.0) | (g2 - g2 != 0.0)   # -0.0 >= 0; NaN, inf
    k, = xp.select((k_given,), (lambda: (K_I,),), lambda: (integral_gain_rule(g1, g2),))
    checked = integral | k_given
    unstable = checked & ((k - k != 0.0) | (k >= 0.0))       # k - k: NaN for inf and NaN
    destabilising = checked & (-k >= g1 * g2)
    return g1, g2, k, xp.where(integral, k, 0.0), degenerate, unstable, destabilising


def closed_loop_poles(g_pos: float, g_vel: float, K_I: float = 0.0, gain: float = 1.0) -> np.ndarray:
    r"""Poles of one task axis, :math:`\ddot e = \gamma (g_i e + g_{i+n} \dot e + K_I \int e)`.

    ``gain`` (:math:`\gamma`) is the ratio of true to assumed task-space
    acceleration per unit command; 1 for a perfect model. The characteristic
    polynomial is :math:`s^3 - \gamma g_{i+n} s^2 - \gamma g_i s - \gamma K_I`
    (with :math:`K_I = 0`, the factor ``s`` is dropped).
    """
    if K_I == 0.0:
        return np.roots([1.0, -gain * g_vel, -gain * g_pos])
    return np.roots([1.0, -gain * g_vel, -gain * g_pos, -gain * K_I])


@dataclass(frozen=True)
class AxisGains:
    g_pos: float
    g_vel: float
    K_I: float          # 0 where integral action is off


@dataclass(slots=True)
class ControlOutput:
    """One evaluation of the task-space control law (floats, or arrays per case in a batch)."""

    tau: tuple      # commanded joint torques (n), N m (before any saturation)
    e: tuple        # task position error p - p_ref (m axes), m
    ed: tuple       # task velocity error (m), m/s
    u: tuple        # commanded task acceleration (m), m/s^2
    saturated: bool  # some |tau_i| > tau_max_i (the controller's assumed limits)
    m_load_hat: float = 0.0   # payload estimate in tau, kg (0 without estimation)
    measured: tuple = ()      # (q, qd) of this output, kept for the payload estimator's update
    # a batch's per-case flag of a singular pose (one case raises instead); keyword-only, so that
    # fields added later keep their positions
    singular: bool = field(default=False, kw_only=True)
    com_hat: tuple = field(default=(0.0, 0.0, 0.0), kw_only=True)   # payload centre of mass estimate, m (tip frame)
    # with limit_scaling: the commanded task acceleration was scaled back to the torque limits
    limited: bool = field(default=False, kw_only=True)


def control_terms(model, gains, feedforward: bool, q, qd, p_ref, v_ref, a_ref, z) -> tuple:
    r"""The arithmetic of :func:`control_law` before its pose check: ``(P, e, ed, u, x)``.

    ``P`` is the pose of the nominal ``model`` (:data:`TASK_MODEL`: ``model.pose(q)``), ``e = p(q) - p_ref``,
    ``ed = J(q) qd - v_ref``, ``u`` the command of eq. (13) and :math:`x = u - \dot J \dot q`,
    the task acceleration :func:`control_torque` maps to joint torques, ``m`` entries each. Only arithmetic:
    the entries may be floats, arrays or the tracer values from which :mod:`fmu_controller.law_kernel`
    generates the compiled law (``feedforward``: a Python bool, or a traced Boolean).
    """
    P = model.pose(q)
    p, v, jdq = model.task_kinematics(P, qd)
    e = tuple(pi - ri for pi, ri in zip(p, p_ref, strict=True))
    ed = tuple(vi - ri for vi, ri in zip(v, v_ref, strict=True))
    u = tuple(g.g_pos * ei + g.g_vel * di + g.K_I * zi for g, ei, di, zi in zip(gains, e, ed, z, strict=True))
    u = model.xp.select((feedforward,), (lambda: tuple(ui + ri for ui, ri in zip(u, a_ref, strict=True)),),
                        lambda: u)
    return P, e, ed, u, tuple(ui - ji for ui, ji in zip(u, jdq, strict=True))


def control_torque(model, q, qd, P, x) -> tuple:
    r"""The torque of eq. (7) for task acceleration ``x`` at a regular pose ``P`` (:func:`control_terms`):
    :math:`\tau = M(q) J(q)^{-1} x + h(q, \dot q)`, :math:`h = n(q, \dot q) + g(q) + V \dot q`
    (``model.task_solve``, ``model.task_torque``). Only arithmetic (see :func:`control_terms`)."""
    return model.task_torque(q, qd, P, model.task_solve(P, x))


def control_law(model, gains, feedforward: bool, singular_tol: float, tau_max,
                q, qd, p_ref, v_ref, a_ref, z) -> ControlOutput:
    r"""The task-space control law, eqs. (13) and (7), for integral state ``z`` (stateless).

    .. math::

        u &= \ddot x_0 + g_{pos} \Delta x + g_{vel} \Delta \dot x + K_I z, \quad
        \Delta x = p(q) - p_{ref} \\
        \tau &= M(q) J(q)^{-1} (u - \dot J \dot q) + n(q, \dot q) + g(q) + V \dot q

    per task axis ``i = 1 .. m`` and joint ``1 .. n``, with the nominal ``model``'s kinematics and dynamics
    (:data:`TASK_MODEL`; the trigonometry of the pose is evaluated once): :func:`control_terms`, the pose
    check, then :func:`control_torque`. Written once for one case (floats, ``model`` an
    :class:`~fmu_plant.arm.ArmModel` or :class:`~fmu_plant.chain.ChainModel`: a singular pose raises) and for
    a batch (arrays, an :class:`~fmu_plant.arm.ArmBatch` or a :class:`~fmu_plant.chain.ChainBatch`: flagged in
    ``singular``).

    Parameters
    ----------
    model : ArmEquations or ChainEquations
        The controller's nominal model.
    gains : m AxisGains
        Per task axis (their entries may be per-case arrays); ``K_I = 0`` where
        integral action is off.
    feedforward : bool
        Add the reference acceleration (eq. 13).
    singular_tol : float
        Poses within this of a singular Jacobian are rejected (``model.check_task_pose``).
    tau_max : n floats
        The limits of the saturation flag :func:`~fmu_plant.arm.exceeds`.
    q, qd : n-tuples
        Joint angles and velocities.
    p_ref, v_ref, a_ref, z : m-tuples
        The reference and the integral of ``Delta x``.
    """
    P, e, ed, u, x = control_terms(model, gains, feedforward, q, qd, p_ref, v_ref, a_ref, z)
    singular = model.check_task_pose(q, P, singular_tol)    # before the solve: it divides by det J
    tau = control_torque(model, q, qd, P, x)
    return ControlOutput(tau, e, ed, u, exceeds(tau, tau_max), singular=singular)


def integral_rate(xp: ArrayNamespace, e, integrating, hold) -> tuple:
    r"""The integrators' input :math:`\dot z_i = e_i` where axis (or joint) ``i`` integrates,
    0 elsewhere, and 0 on every axis while ``hold`` (anti-windup: conditional integration
    while a commanded torque exceeds its limit).

    The one anti-windup rule: the sampled cores (forward Euler,
    :meth:`SampledIntegrator.advance`), the continuous closed loop and the batch use it.
    ``integrating`` holds Booleans (or 0/1), so a switched-off entry is a signed zero.
    """
    keep = xp.where(hold, 0.0, 1.0)
    return tuple(ei * ii * keep for ei, ii in zip(e, integrating, strict=True))


def integrate(z, h, rate) -> tuple:
    r"""One forward-Euler step of the integrators, :math:`z + h \dot z` (the sampled cores and the batch)."""
    return tuple(zi + h * di for zi, di in zip(z, rate, strict=True))
