"""Task-space controller: exact linearisation (eq. 7) plus LQR-PI (eqs. 11-13) for an arm of ``n`` joints and
``m = n`` task axes, reading its nominal model through :data:`TASK_MODEL` only (the paper's arm, a chain described as
data). Holds the LQR design, :class:`ControllerConfig`, the law's equations over an array namespace
(:func:`control_law`) and :class:`TaskSpaceControllerCore`. The law and its sign convention: ``docs/model.md``,
"The task-space control law".

Imports: :mod:`fmu_common`, :mod:`fmu_plant.arm`, :mod:`fmu_plant.chain`, :mod:`fmu_controller.payload_estimator`,
:mod:`fmu_controller.torque_limit`, :mod:`fmu_controller.velocity_filter`.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, bounded, check_fields
from fmu_common.codegen import call_compiled
from fmu_common.toolchain import ProcessLocal
from fmu_common.xp import MATH, ArrayNamespace
from fmu_controller.payload_estimator import (BANDWIDTH, ESTIMATE, ESTIMATE_MIN, ESTIMATORS, axis_bandwidth,
                                              estimator_settings, make_estimator)
from fmu_controller.torque_limit import limit_scale
from fmu_controller.velocity_filter import VelocityFilter
from fmu_plant.arm import (ArmEquations, ArmModel, ArmParams, InvalidParameterError, all_finite, check_inputs,
                           checked_replace, exceeds)
from fmu_plant.chain import ChainDescription, ChainModel

__all__ = [
    "TASK_MODEL",
    "nominal_model",
    "lqr_gains",
    "lqr_gains_riccati",
    "integral_gain_rule",
    "closed_loop_poles",
    "ControllerConfig",
    "AxisGains",
    "TaskSpaceControllerCore",
    "ControlOutput",
    "control_law",
    "control_terms",
    "control_torque",
    "integral_rate",
    "integrate",
    "lqr_design",
    "axis_design",
    "same_floats",
    "SampledIntegrator",
]


TASK_MODEL = ("n", "m", "tau_max", "xp", "pose", "task_kinematics", "task_singular", "check_task_pose",
              "task_solve", "task_torque", "task_gravity")
r"""What the law reads of its nominal model (:class:`fmu_plant.arm.ArmEquations` and
:class:`fmu_plant.chain.ChainEquations` provide it): ``n`` joints, ``m`` task coordinates, the torque limits
``tau_max`` (``n``), the array namespace ``xp``; ``pose(q) -> P`` (the pose's trigonometry, evaluated once),
``task_kinematics(P, qd) -> (p, J qd, Jdot qd)`` (``m`` each), ``task_singular(P, tol)`` and
``check_task_pose(q, P, tol)`` (one case raises, a batch flags), ``task_solve(P, x)`` :math:`= J^{-1} x`,
``task_torque(q, qd, P, a)`` :math:`= M(q) a + h(q, \dot q)` with :math:`h = C \dot q + g + V \dot q`, and
``task_gravity(q, P)`` :math:`= g(q)`."""


def nominal_model(nominal: ArmParams | ChainDescription):
    """The law's nominal model of ``nominal``: :class:`~fmu_plant.arm.ArmModel` of an
    :class:`~fmu_plant.arm.ArmParams`, :class:`~fmu_plant.chain.ChainModel` of a
    :class:`~fmu_plant.chain.ChainDescription`."""
    return ArmModel(nominal) if isinstance(nominal, ArmParams) else ChainModel(nominal)


def _sizes(nominal) -> tuple[int, int]:
    """``(n, m)`` of a nominal model's parameters (checked: an ArmParams or a ChainDescription)."""
    if isinstance(nominal, ArmParams):
        return ArmEquations.n, ArmEquations.m
    if isinstance(nominal, ChainDescription):
        return nominal.n, nominal.m
    raise InvalidParameterError(f"nominal must be ArmParams or a ChainDescription, got {type(nominal).__name__}")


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


def _per_axis(name, v, size, kind=float):
    """``v`` as a tuple of ``size`` entries of ``kind`` (``float``, or None; ``bool``); one value stands for all."""
    vals = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v] * size
    if len(vals) != size:
        raise InvalidParameterError(f"{name} must have {size} entries, got {len(vals)}: {v!r}")
    out = []
    for i, x in enumerate(vals):
        if kind is bool:
            if not isinstance(x, (bool, np.bool_)):
                raise InvalidParameterError(f"{name}[{i + 1}] must be a Boolean, got {x!r}")
            out.append(bool(x))
        elif x is None:
            out.append(None)
        else:
            try:
                out.append(float(x))
            except (TypeError, ValueError):
                raise InvalidParameterError(f"{name}[{i + 1}] must be a number, got {x!r}") from None
    return tuple(out)


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the task-space controller (SI units, one entry per task axis or joint).

    The sizes come from the nominal model: ``m`` task axes (x, y, z of the paper's arm; x, z of a planar
    chain) and ``n = m`` joints. A per-axis or per-joint field may be one number for all its entries.

    Parameters
    ----------
    dx_max, dv_max, u_max : m floats
        Maximum acceptable position deviation (m), velocity deviation (m/s,
        ``inf`` for none) and feedback acceleration (m/s^2): Bryson's rule for eq. (10).
        The paper's ``q = 1e4, 0, p = 1`` are ``dx_max = 0.01, dv_max = inf, u_max = 1``.
    zeta_min : float
        If > 0, the velocity gain is raised so that each axis' relative damping
        is at least ``zeta_min`` (``zeta_min = 1``: no overshoot, Section 3).
    integral : m Booleans
        Integral action per axis (eq. 12).
    K_I : m floats or None
        Integral gains (must be < 0 in this sign convention); ``None`` takes the
        paper's rule ``g_i^2 / (5 g_{i+n})``.
    feedforward : bool
        Acceleration feedforward (eq. 13).
    tau_max : n floats or None
        Torque limit assumed for anti-windup, N m. While any commanded torque
        exceeds it, the integrators hold (conditional integration). None: the
        nominal model's (``ArmParams.tau_max``, the chain's joints' ``tau_max``).
    anti_windup : bool
    singular_tol : float
        Poses with ``r / (l2 + l3)`` or ``|sin q3|`` (the paper's arm), or the normalised manipulability
        (a chain), below this are rejected.
    nominal : ArmParams or ChainDescription
        The controller's model of the arm (knows nothing of the payload); it sets ``n`` and ``m``.
    payload_estimation : bool
        Estimate the payload mass at the tip online and add it to the model of eq. (7)
        (:mod:`fmu_controller.payload_estimator`; the paper's arm only).
    estimator_bandwidth, regressor_bandwidth : float
        The estimator's and its regressor filter's bandwidths, rad/s (>= 0); 0 takes the
        rules ``sqrt(-g_pos)`` (the slowest axis) and 5 times the estimator's bandwidth.
    m_load_hat0, m_load_hat_min, m_load_hat_max : float
        Initial estimate and its projection bounds, kg (``0 <= min <= hat0 <= max``).
    estimator_kind : {"gradient", "iv"}
        ``gradient``: the normalised-gradient estimate of the mass at the tip; ``iv``: instrumental
        variables with exponential forgetting, robust to measurement noise
        (:class:`~fmu_controller.payload_estimator.InstrumentalEstimator`).
    estimate_com : bool
        With ``iv``: also estimate the payload's first moments (its centre of mass in the arm's plane).
    limit_scaling : bool
        Scale the commanded task acceleration to the torque limits ``tau_max``
        (:mod:`fmu_controller.torque_limit`) instead of leaving the clip to the actuators.
    velocity_filter : float
        Crossover of the law's complementary velocity filter, rad/s (0: none): below it the velocity is
        the measured angles' difference quotient, above it the measured velocity
        (:mod:`fmu_controller.velocity_filter`); the payload estimator sees the raw measurements.
    """

    # the declared sizes are the paper's arm's (its parameter table); __post_init__ sizes them by the model
    dx_max: tuple = bounded(0.01, bounds=POSITIVE, size=3)
    dv_max: tuple = bounded(math.inf, bounds=POSITIVE, size=3, allow_inf=True)
    u_max: tuple = bounded(1.0, bounds=POSITIVE, size=3)
    zeta_min: float = bounded(0.0, bounds=NON_NEGATIVE)
    integral: tuple = False
    K_I: tuple = None
    feedforward: bool = True
    tau_max: tuple = bounded(None, bounds=POSITIVE, size=3, optional=True)
    anti_windup: bool = True
    singular_tol: float = bounded(1e-3, min=0.0, max=1.0, min_exclusive=True, max_exclusive=True)
    nominal: ArmParams = field(default_factory=ArmParams)
    payload_estimation: bool = False
    estimator_bandwidth: float = bounded(0.0, bounds=BANDWIDTH)
    regressor_bandwidth: float = bounded(0.0, bounds=BANDWIDTH)
    m_load_hat0: float = bounded(0.0, bounds=ESTIMATE)
    m_load_hat_min: float = bounded(0.0, bounds=ESTIMATE_MIN)
    m_load_hat_max: float = bounded(100.0, bounds=ESTIMATE)
    estimator_kind: str = "gradient"
    estimate_com: bool = False
    limit_scaling: bool = False
    velocity_filter: float = bounded(0.0, bounds=NON_NEGATIVE, unit="rad/s", why="(0: none)")

    def __post_init__(self) -> None:
        s = object.__setattr__
        n, m = _sizes(self.nominal)
        if n != m:
            raise InvalidParameterError(f"the law of eq. (7) inverts J: it needs as many joints as task axes, the "
                                        f"nominal model has {n} joints and {m} task axes")
        # the declared bounds (also the FMU's: CONTROLLER_TABLE), sized by the model
        check_fields(self, sizes={"dx_max": m, "dv_max": m, "u_max": m, "tau_max": n})
        if self.tau_max is None:
            s(self, "tau_max", tuple(nominal_model(self.nominal).tau_max))
        s(self, "integral", _per_axis("integral", self.integral, m, bool))
        s(self, "K_I", _per_axis("K_I", self.K_I, m))
        if not isinstance(self.feedforward, (bool, np.bool_)):
            raise InvalidParameterError(f"feedforward must be a Boolean, got {self.feedforward!r}")
        self.gains()  # validates the integral gains
        if not isinstance(self.payload_estimation, (bool, np.bool_)):
            raise InvalidParameterError(f"payload_estimation must be a Boolean, got {self.payload_estimation!r}")
        if self.payload_estimation and not isinstance(self.nominal, ArmParams):
            raise InvalidParameterError("payload_estimation = true needs the paper's arm as the nominal model (the "
                                        "estimator is written for its 3 joints)")
        self.estimator()  # validates the estimator's tuning
        if self.estimator_kind not in ESTIMATORS:
            raise InvalidParameterError(f"estimator must be one of {ESTIMATORS}, got {self.estimator_kind!r}")
        if not isinstance(self.estimate_com, (bool, np.bool_)):
            raise InvalidParameterError(f"estimate_com must be a Boolean, got {self.estimate_com!r}")
        if not isinstance(self.limit_scaling, (bool, np.bool_)):
            raise InvalidParameterError(f"limit_scaling must be a Boolean, got {self.limit_scaling!r}")
        if self.estimate_com and self.estimator_kind != "iv":
            raise InvalidParameterError("estimate_com = true needs estimator = 'iv' (the gradient estimator has "
                                        "the mass only)")

    def with_updates(self, **changes) -> ControllerConfig:
        return checked_replace(self, "controller", changes)

    def estimator(self):
        """The payload estimator's resolved :class:`~fmu_controller.payload_estimator.EstimatorSettings`."""
        return estimator_settings(self.estimator_bandwidth, self.regressor_bandwidth, self.m_load_hat0,
                                  self.m_load_hat_min, self.m_load_hat_max,
                                  axis_bandwidth(MATH, tuple(g.g_pos for g in self.gains())))

    @property
    def n(self) -> int:
        """The number of joints (the nominal model's)."""
        return _sizes(self.nominal)[0]

    @property
    def m(self) -> int:
        """The number of task axes (the nominal model's)."""
        return _sizes(self.nominal)[1]

    def gains(self) -> tuple[AxisGains, ...]:
        """Per-axis gains (``m``), with the damping floor and integral rule applied and checked."""
        out = []
        for i in range(len(self.dx_max)):
            given = self.K_I[i] is not None
            try:
                g1, g2, k, applied, degenerate, unstable, destabilising = axis_design(
                    MATH, self.dx_max[i], self.dv_max[i], self.u_max[i], self.zeta_min, self.integral[i], given,
                    self.K_I[i] if given else 0.0)
            except (OverflowError, ZeroDivisionError):      # Python raises where C's inf or -0.0 is degenerate
                degenerate = True
            if degenerate:
                raise InvalidParameterError(
                    f"axis {i + 1}: dx_max = {self.dx_max[i]!r}, dv_max = {self.dv_max[i]!r}, u_max = "
                    f"{self.u_max[i]!r} give no usable LQR gains: g_pos and g_vel must be finite and < 0 (the "
                    f"Bryson weights 1/x^2 leave the floating-point range)")
            if unstable:
                raise InvalidParameterError(
                    f"K_I[{i + 1}] = {k!r} is not stable: with u = ... + K_I * integral(p - p_ref) "
                    f"the gain must be < 0 (the paper's 'K_I = 350' is a magnitude: use -350)")
            if destabilising:
                raise InvalidParameterError(
                    f"K_I[{i + 1}] = {k!r} destabilises the designed loop: Routh-Hurwitz needs "
                    f"|K_I| < g_pos * g_vel = {g1 * g2:.6g}")
            out.append(AxisGains(g1, g2, applied))
        return tuple(out)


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


def same_floats(a: tuple, b: tuple) -> bool:
    r"""Whether two tuples of floats are equal to the bit.

    ``==`` takes :math:`-0` for :math:`+0`, whose products and sums differ in sign
    (:math:`0 \cdot (-0) = -0`); here they differ. A NaN matches only itself (the same
    object, as tuple comparison goes), so that a False is never wrong about a change.

    Parameters
    ----------
    a, b : tuple of float

    Returns
    -------
    bool
        ``a == b`` with every zero of the same sign.
    """
    return a == b and all(x != 0.0 or math.copysign(1.0, x) == math.copysign(1.0, y) for x, y in zip(a, b))


class SampledIntegrator:
    """The one state of a sampled controller core: the integral ``z`` of its error.

    A subclass sets ``config`` (with ``anti_windup``) and ``integrating`` (the axes
    or joints that integrate), evaluates its law in :meth:`evaluate` (an output
    with ``saturated``) and says which error it integrates (:meth:`error`).
    """

    integrating: tuple = (False, False, False)       # one per integrator (its size sets the state's)

    def reset(self) -> None:
        self.z = (0.0,) * len(self.integrating)
        self.last = None

    def evaluate(self, q, qd, p_ref, v_ref, a_ref):  # pragma: no cover - subclasses override
        """The control law at these inputs and the current state, without recording it."""
        raise NotImplementedError

    def error(self, out) -> tuple:  # pragma: no cover - subclasses override
        raise NotImplementedError

    def output(self, q, qd, p_ref, v_ref, a_ref):
        """The control law at the current inputs and integral state (zero delay), kept as ``last``."""
        self.last = out = self.evaluate(q, qd, p_ref, v_ref, a_ref)
        return out

    def integrand(self, out) -> tuple:
        """``dz/dt`` for output ``out`` (:func:`integral_rate` with this core's anti-windup)."""
        return integral_rate(MATH, self.error(out), self.integrating, self.config.anti_windup & out.saturated)

    def advance(self, h: float, tau=None) -> bool:
        """Integrate the error of the last ``output`` over a sample of ``h`` seconds
        (forward Euler; held while a commanded torque exceeds the limit: anti-windup).

        ``tau`` is the command the plant received over the sample (see
        :meth:`TaskSpaceControllerCore.advance`); the integral does not use it.

        Returns whether the state changed, to the bit: not where no axis integrates, nor while
        anti-windup holds the integral (then the law's output at the same inputs stays the same).
        """
        if self.last is None:
            raise RuntimeError("advance() called before output()")
        z = self.z
        self.z = integrate(z, h, self.integrand(self.last))
        return not same_floats(self.z, z)

    def get_state(self) -> tuple:
        return self.z

    def set_state(self, z) -> None:
        self.z = tuple(float(v) for v in z)


INPUTS = ("q", "qd", "p_ref", "v_ref", "a_ref")


def _floats(v) -> str:
    """A vector as the messages write it: ``(1, 2.5, -3)`` (``.6g``)."""
    return f"({', '.join(f'{x:.6g}' for x in v)})"


def check_controller_inputs(q, qd, p_ref, v_ref, a_ref) -> None:
    """Raise :class:`~fmu_plant.arm.InvalidInputError` naming the first non-finite entry of the inputs."""
    if not all_finite((*q, *qd, *p_ref, *v_ref, *a_ref)):
        for name, v in zip(INPUTS, (q, qd, p_ref, v_ref, a_ref)):
            check_inputs(name, v)


class TaskSpaceControllerCore(SampledIntegrator, ProcessLocal):
    """The controller as a sampled unit with one internal state: the integral of ``p - p_ref``.

    Call order per sample: :meth:`output` with the inputs at ``t_k`` (returns
    ``tau_k``), then :meth:`advance` by ``h`` (integrates ``Delta x_k`` over the
    sample: forward Euler, held while saturated).

    The sizes are the nominal model's (:func:`nominal_model` of ``config.nominal``): ``n`` joint angles and
    velocities in, ``n`` torques out, ``m`` task axes of reference, error and integral. With the plain
    :class:`~fmu_plant.arm.ArmModel` or a :class:`~fmu_plant.chain.ChainModel` as the nominal model,
    :meth:`evaluate` calls the compiled arithmetic of the law (:attr:`kernel`, generated from
    :func:`control_terms` and :func:`control_torque` by :mod:`fmu_controller.law_kernel`; None where it is
    not available), whose result is Python's to the bit; where it refuses an input or a value is not finite,
    Python decides.
    """

    PROCESS_LOCAL = ("kernel",)                  # the compiled law (ProcessLocal)

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config if config is not None else ControllerConfig()
        self.model = nominal_model(self.config.nominal)
        self.gains = self.config.gains()
        # the gains as the compiled law takes them: g_pos, g_vel, K_I of each task axis
        self.gain_values = tuple(v for g in self.gains for v in (g.g_pos, g.g_vel, g.K_I))
        self._load_kernels()
        self.integrating = tuple(g.K_I != 0.0 for g in self.gains)
        cfg = self.config
        self.vfilter = VelocityFilter(cfg.velocity_filter, self.model.n) if cfg.velocity_filter > 0.0 else None
        self.estimator = (make_estimator(cfg.estimator_kind, cfg.nominal, cfg.estimator(), cfg.tau_max,
                                         cfg.estimate_com) if cfg.payload_estimation else None)
        self.reset()

    def _load_kernels(self) -> None:
        """:attr:`kernel`: the compiled law of this controller's ``feedforward``, if its model is the plain
        ArmModel or a ChainModel and the law is available (None: the Python path), and :attr:`model_args`, the
        nominal model's coefficients as the law takes them."""
        from .law_kernel import compiled_chain_law, compiled_law     # here: generated from this one's functions

        m = self.model
        if type(m) is ArmModel:
            self.kernel = compiled_law(self.config.feedforward).function
            self.model_args = (m.geometry, m.inertial, m.friction)
        elif type(m) is ChainModel:
            self.kernel = compiled_chain_law(self.config.feedforward, m.n).function
            self.model_args = (m.coefficient_values, 1.0 if m.description.load_model == "mass" else 0.0)
        else:
            self.kernel = self.model_args = None

    def reset(self) -> None:
        super().reset()
        self.limit_reported = False       # the torque-limit warning is given once per run
        self.limit_message = None
        if getattr(self, "vfilter", None) is not None:
            self.vfilter.reset()
        if self.estimator is not None:
            self.estimator.reset()

    def advance(self, h: float, tau=None) -> bool:
        """Integrate the error (:meth:`SampledIntegrator.advance`) and update the payload
        estimate with the applied (saturated) torque, whether saturated or not.

        ``tau`` is the command the estimator takes as held over the sample (None: the last output's, the
        controller's own command of the step, which the controller FMUs and ``simulate_direct`` pass in every
        algorithm: an FMU cannot know which output a master handed the plant). The estimator's sample closes
        at the last output's ``q, qd``. Returns whether the state changed (always, with the estimator)."""
        if self.estimator is not None and self.last is not None:
            q, qd = self.last.measured
            self.estimator.update(q, qd, self.estimator.applied(self.last.tau if tau is None else tau), h)
        if self.vfilter is not None and self.last is not None:
            self.vfilter.advance(self.last.measured[0], self.last.measured[1], h)
        return super().advance(h) or self.estimator is not None or self.vfilter is not None

    def get_state(self) -> tuple:
        """The integral ``z`` (``m`` floats), then the estimator's state if estimation is on, then the velocity
        filter's (``2 n + 1`` floats) if it is on."""
        s = self.z if self.estimator is None else self.z + self.estimator.get_state()
        return s if self.vfilter is None else s + self.vfilter.state

    def set_state(self, state) -> None:
        state = tuple(state)
        n = len(state) - (self.vfilter.size if self.vfilter is not None else 0)
        m = len(self.integrating)
        super().set_state(state[:m])
        if self.estimator is not None:
            self.estimator.set_state(state[m:n])
        if self.vfilter is not None:
            self.vfilter.state = tuple(float(v) for v in state[n:])

    def error(self, out) -> tuple:
        return out.e

    def evaluate(self, q, qd, p_ref, v_ref, a_ref) -> ControlOutput:
        """The control law at these inputs and the current integral state (and payload estimate)."""
        cfg = self.config
        measured = qd
        if self.vfilter is not None:
            qd = self.vfilter.estimate(q, measured)
        out = self._compiled_output(q, qd, p_ref, v_ref, a_ref) if self.kernel is not None else None
        if out is None:                 # no compiled law, or it refused: Python decides (its result or its error)
            check_controller_inputs(q, qd, p_ref, v_ref, a_ref)
            out = control_law(self.model, self.gains, cfg.feedforward, cfg.singular_tol, cfg.tau_max,
                              q, qd, p_ref, v_ref, a_ref, self.z)
        est = self.estimator
        if est is not None:
            tau = tuple(t + d for t, d in zip(out.tau, est.torque(q, out.u, qd)))
            out = ControlOutput(tau, out.e, out.ed, out.u, exceeds(tau, cfg.tau_max), est.m_hat,
                                (tuple(q), tuple(measured)), singular=out.singular,
                                com_hat=est.com_hat() if hasattr(est, "com_hat") else (0.0, 0.0, 0.0))
        if cfg.limit_scaling:
            out = self._limit(out, q, qd)
        if self.vfilter is not None:
            out = replace(out, measured=(tuple(q), tuple(measured)))
        if not all_finite(out.tau):
            raise FloatingPointError(f"control law gave non-finite torque {out.tau} at q = {q}")
        return out

    def _limit(self, out: ControlOutput, q, qd) -> ControlOutput:
        """``out`` with its task acceleration scaled to the torque limits (:func:`limit_scale`; ``limited``
        where it was scaled back), and the warning, once per reset, the first time it is: the command, the
        scale and what holding the arm still at this pose takes (gravity with the payload's estimate)."""
        m, cfg, est = self.model, self.config, self.estimator
        P = m.pose(q)
        jdq = m.task_kinematics(P, qd)[2]
        tau_b = control_torque(m, q, qd, P, tuple(-j for j in jdq))
        zero = (0.0,) * m.m
        if est is not None:
            tau_b = tuple(t + d for t, d in zip(tau_b, est.torque(q, zero, qd)))
        tau, s, _ = limit_scale(MATH, out.tau, tau_b, cfg.tau_max)
        if s < 1.0 and not self.limit_reported:
            self.limit_reported = True
            hold = m.task_gravity(q, P)
            if est is not None:
                hold = tuple(t + d for t, d in zip(hold, est.torque(q, zero, (0.0,) * m.n)))
            load = f" with the estimated payload of {est.m_hat:.6g} kg" if est is not None else ""
            self.limit_message = (
                f"the task needs tau = {_floats(out.tau)} N m, beyond tau_max = {_floats(cfg.tau_max)} N m: its "
                f"acceleration is scaled by {s:.6g} (torque_limited), and the tip lags the reference as little as "
                f"the limits allow; holding the arm at q = {_floats(q)} rad{load} needs tau = {_floats(hold)} N m")
            logging.getLogger("fmu_controller").warning(self.limit_message)
        return replace(out, tau=tau, saturated=exceeds(tau, cfg.tau_max), limited=s < 1.0)

    def _compiled_output(self, q, qd, p_ref, v_ref, a_ref) -> ControlOutput | None:
        """:func:`control_law` with the compiled arithmetic; None where the kernel refuses an argument, an
        input is not finite or a result is not (where Python might raise: it decides)."""
        m = self.model
        terms = call_compiled(self.kernel, q, qd, p_ref, v_ref, a_ref, self.z, self.gain_values, *self.model_args)
        if terms is None:
            return None
        P, e, ed, u, tau = terms
        cfg = self.config
        if type(m) is ChainModel:       # the compiled law returns its pose flattened: the chain's (u, o) of pairs
            n = m.n
            P = (tuple(zip(P[0:2 * n:2], P[1:2 * n:2])), tuple(zip(P[2 * n::2], P[2 * n + 1::2])))
        singular = m.check_task_pose(q, P, cfg.singular_tol)    # as control_law's, on the same pose
        return ControlOutput(tau, e, ed, u, exceeds(tau, cfg.tau_max), singular=singular)
