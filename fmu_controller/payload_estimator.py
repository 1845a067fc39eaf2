r"""Online estimate of the payload at the tip, from joint states and applied torques.

Holds the estimators (the normalised gradient on the mass, :class:`InstrumentalEstimator` with forgetting on
the mass and its first moments), their tuning (:class:`EstimatorSettings`, :func:`estimator_settings`, the
bounds :data:`BANDWIDTH`, :data:`ESTIMATE`) and the straight-line arithmetic the C controller is traced from
(the regressor, its filter, the gradient step, the estimate's torque). The derivation, the tuning rules and
the stability argument: ``docs/model.md`` ("Online payload estimation").

Imports: :mod:`fmu_common.bounds`, :mod:`fmu_common.xp`, :mod:`fmu_plant.arm`, numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fmu_common.bounds import Bounds
from fmu_common.xp import MATH, ArrayNamespace
from fmu_plant.arm import ArmEquations, ArmModel, ArmParams, InvalidParameterError, payload_coefficients

__all__ = ["EstimatorSettings", "estimator_settings", "PayloadEstimator", "PayloadCompensated", "payload_torque",
           "tip_mass_torque", "regressor_terms", "gradient_step", "STATE_SIZE", "axis_bandwidth", "bandwidths",
           "applied_torque", "REGRESSOR_RATIO", "PHI_FLOOR", "ESTIMATORS", "InstrumentalEstimator", "CoefficientModel",
           "parameter_columns", "momentum_terms", "solve_regularised", "iv_step", "make_estimator"]

REGRESSOR_RATIO = 5.0   # regressor filter bandwidth / estimator bandwidth (the rule for lambda_f = 0)
PHI_FLOOR = 0.1         # phi_0, N m/kg: below this regressor size the update fades out (no division by 0)
# the tuning's bounds (ControllerConfig's fields and estimator_settings use these)
BANDWIDTH = Bounds(min=0.0, unit="rad/s", why="(0: the rule)")
ESTIMATE = Bounds(min=0.0, unit="kg")
ESTIMATE_MIN = Bounds(min=0.0, unit="kg", why="(a negative estimate can make M_0 + m J^T J singular)")
STATE_SIZE = 14         # m_hat, Y[3], Phi[3], the open sample's y[3] and phi[3] and its h (0: none open)


@dataclass(frozen=True)
class EstimatorSettings:
    """The estimator's resolved tuning (SI units).

    Attributes
    ----------
    bandwidth : float
        :math:`\\lambda_m`, rad/s: the rate at which the estimation error decays.
    regressor_bandwidth : float
        :math:`\\lambda_f`, rad/s: the bandwidth of the filter on both sides of the regression.
    m_hat0, m_min, m_max : float
        Initial estimate and projection bounds, kg (``m_min <= m_hat0 <= m_max``).
    """

    bandwidth: float
    regressor_bandwidth: float
    m_hat0: float
    m_min: float
    m_max: float


def estimator_settings(bandwidth: float, regressor_bandwidth: float, m_hat0: float, m_min: float,
                       m_max: float, axis_bandwidth: float) -> EstimatorSettings:
    r"""Check the tuning and resolve the rules.

    ``bandwidth = 0`` takes :math:`\lambda_m = \omega_n = \sqrt{-g_{pos}}` (``axis_bandwidth``,
    the task loop's natural frequency); ``regressor_bandwidth = 0`` takes
    :math:`\lambda_f =` :data:`REGRESSOR_RATIO` :math:`\lambda_m`.

    Raises
    ------
    InvalidParameterError
        A negative or non-finite bandwidth, ``m_min < 0``, or bounds that do not hold ``m_hat0``.
    """
    vals = {name: b.check(name, v) for name, v, b in (
        ("estimator_bandwidth", bandwidth, BANDWIDTH), ("regressor_bandwidth", regressor_bandwidth, BANDWIDTH),
        ("m_load_hat0", m_hat0, ESTIMATE), ("m_load_hat_min", m_min, ESTIMATE_MIN),
        ("m_load_hat_max", m_max, ESTIMATE))}
    if not vals["m_load_hat_min"] <= vals["m_load_hat0"] <= vals["m_load_hat_max"]:
        raise InvalidParameterError(
            f"need m_load_hat_min <= m_load_hat0 <= m_load_hat_max, got {vals['m_load_hat_min']!r}, "
            f"{vals['m_load_hat0']!r}, {vals['m_load_hat_max']!r}")
    lam, lam_f = bandwidths(MATH, vals["estimator_bandwidth"], vals["regressor_bandwidth"], float(axis_bandwidth))
    return EstimatorSettings(lam, lam_f, vals["m_load_hat0"], vals["m_load_hat_min"], vals["m_load_hat_max"])


def axis_bandwidth(xp: ArrayNamespace, g_pos) -> float:
    r"""The task loop's slowest natural frequency :math:`\min_i \sqrt{-g_{pos,i}}`, rad/s (the axes'
    position gains ``g_pos``), the rule of ``estimator_bandwidth = 0``."""
    out = xp.sqrt(-g_pos[0])
    for g in g_pos[1:]:
        out = xp.minimum(out, xp.sqrt(-g))
    return out


def bandwidths(xp: ArrayNamespace, bandwidth, regressor_bandwidth, axis) -> tuple:
    r"""``(lambda_m, lambda_f)`` of checked bandwidths (>= 0) with the rules for 0: ``axis``
    (:func:`axis_bandwidth`) and :data:`REGRESSOR_RATIO` :math:`\lambda_m`."""
    lam = xp.where(bandwidth != 0.0, bandwidth, axis)
    return lam, xp.where(regressor_bandwidth != 0.0, regressor_bandwidth, REGRESSOR_RATIO * lam)


def applied_torque(xp: ArrayNamespace, tau, tau_max) -> tuple:
    """The torque the actuators deliver for the command ``tau``: clipped to ``+-tau_max`` (the plant's clip)."""
    return tuple(xp.clip(t, -m, m) for t, m in zip(tau, tau_max))


def payload_torque(model: ArmModel, q, a_task, m_hat: float) -> tuple:
    r"""The joint torques that carry a point mass ``m_hat`` at the tip at task acceleration ``a_task``:
    :math:`\hat m J(q)^T (a + g e_z)`, N m (``g`` is ``model``'s; :func:`tip_mass_torque`)."""
    q1, q2, q3 = (float(v) for v in q)
    return tip_mass_torque(model, model.shape(q1, q2, q3), a_task, m_hat, model.params.g)


def tip_mass_torque(model: ArmEquations, S, a_task, m_hat, g) -> tuple:
    r""":math:`\hat m J^T (a + g e_z)` at the pose ``S`` (:meth:`~fmu_plant.arm.ArmEquations.shape`):
    straight-line arithmetic, the Jacobian of :meth:`~fmu_plant.arm.ArmModel.jacobian` and the sums of
    ``J.T @ a`` in their order (the traced C of the C controller, :mod:`fmu_controller.law_kernel`)."""
    c1, s1, _, s2, c23, s23, _, _, r = S
    l2, l3, _ = model.geometry
    a = -l2 * s2 - l3 * s23                 # dr/dq2
    b = -l3 * s23                           # dr/dq3
    J = ((-r * s1, a * c1, b * c1), (r * c1, a * s1, b * s1), (0.0, r, l3 * c23))
    x = (a_task[0], a_task[1], a_task[2] + g)
    return tuple(m_hat * ((J[0][k] * x[0] + J[1][k] * x[1]) + J[2][k] * x[2]) for k in range(3))


def _mass_derivatives(model: ArmEquations, q2, q3, S) -> tuple:
    r"""The non-zero :math:`\partial_k M_{ij}` of :meth:`~fmu_plant.arm.ArmModel.mass_matrix_derivatives`:
    ``(d_001, d_002, d_112, d_122)`` (``d_212 = d_122``)."""
    n_1 = model.dynamics_terms(q2, q3, 1.0, 0.0, 0.0, S)[4:7]
    n_2 = model.dynamics_terms(q2, q3, 0.0, 1.0, 0.0, S)[4:7]
    n_3 = model.dynamics_terms(q2, q3, 0.0, 0.0, 1.0, S)[4:7]
    return -2.0 * n_1[1], -2.0 * n_1[2], -2.0 * n_2[2], n_3[1]


def _quadratic(d, w1, w2, w3) -> tuple:
    r""":math:`\dot q^T \partial_k M \dot q` for ``k = 1, 2, 3`` from :func:`_mass_derivatives`' ``d``:
    the sum over ``i, j`` in that order of :math:`(\partial_k M_{ij} \dot q_i) \dot q_j` from 0."""
    d001, d002, d112, d122 = d
    return (0.0, 0.0 + d001 * w1 * w1,
            0.0 + d002 * w1 * w1 + d112 * w2 * w2 + d122 * w2 * w3 + d122 * w3 * w2)


def regressor_terms(nominal: ArmEquations, bare: ArmEquations, unit: ArmEquations, q, qd) -> tuple:
    r"""``(pi_0, beta_0, w, beta_L)`` at one sample, 3 values each: the nominal momentum
    :math:`M_0 \dot q` and its rate without torque :math:`\beta_0` (eq. M of the module docstring), and
    the same for a unit tip mass, the difference of the models ``unit`` and ``bare`` (the nominal with a
    point mass of 1 kg and of 0 kg at the tip). Straight-line arithmetic on the models' equations (their
    ``xp``; the pose's trigonometry evaluated once): Python's and the traced C's. The sums of the products
    :math:`M \dot q` are fused multiply-adds in the order of numpy's ``M @ qd`` (OpenBLAS's ``dgemv`` on
    machines with FMA), so that the estimate is the one numpy's regressor gives there."""
    q1, q2, q3 = q
    w1, w2, w3 = qd
    S = nominal.shape(q1, q2, q3)
    m11, m22, m23, m33, _, _, _, g2, g3 = nominal.dynamics_terms(q2, q3, 0.0, 0.0, 0.0, S)
    f1, f2, f3 = nominal.friction
    e = _quadratic(_mass_derivatives(nominal, q2, q3, S), w1, w2, w3)
    fma = nominal.xp.fma
    pi0 = (m11 * w1, fma(m23, w3, m22 * w2), fma(m33, w3, m23 * w2))
    beta0 = (0.5 * e[0] - 0.0 - f1 * w1, 0.5 * e[1] - g2 - f2 * w2, 0.5 * e[2] - g3 - f3 * w3)
    u = unit.dynamics_terms(q2, q3, 0.0, 0.0, 0.0, S)
    b = bare.dynamics_terms(q2, q3, 0.0, 0.0, 0.0, S)
    l11, l22, l23, l33 = (u[i] - b[i] for i in range(4))
    w = (l11 * w1, fma(l23, w3, l22 * w2), fma(l33, w3, l23 * w2))
    dL = tuple(x - y for x, y in zip(_mass_derivatives(unit, q2, q3, S), _mass_derivatives(bare, q2, q3, S)))
    eL = _quadratic(dL, w1, w2, w3)
    betaL = (0.5 * eL[0] - (0.0 - 0.0), 0.5 * eL[1] - (u[7] - b[7]), 0.5 * eL[2] - (u[8] - b[8]))
    return pi0, beta0, w, betaL


def gradient_step(xp: ArrayNamespace, state: tuple, meas: tuple, settings: tuple) -> tuple:
    r"""One sample of the gradient estimator (the module docstring): close the sample that ended at
    ``meas``, update the estimate, open the next one. Straight-line arithmetic on ``xp``.

    ``state = (m_hat, Y[3], Phi[3], open_y[3], open_phi[3], h_open)`` (:data:`STATE_SIZE`; ``h_open``, the
    open sample's length, 0 before the first: nothing is updated then); ``meas = (pi0[3], beta0[3], w[3],
    betaL[3], tau[3], h)`` (:func:`regressor_terms`, the torque applied over the next sample of ``h``);
    ``settings = (lambda_m, lambda_f, m_min, m_max)``.
    """
    m, Y, Phi, open_y, open_phi, hs = state[0], state[1:4], state[4:7], state[7:10], state[10:13], state[13]
    pi0, beta0, w, betaL, tau, h = meas
    lam, lam_f, m_min, m_max = settings
    on = hs > 0.0
    div = xp.where(on, hs, 1.0)
    y = tuple((open_y[j] + 0.5 * hs * beta0[j] - pi0[j]) / div for j in range(3))
    phi = tuple((open_phi[j] + w[j] - 0.5 * hs * betaL[j]) / div for j in range(3))
    a = -xp.expm1(-lam_f * hs)
    Yn = tuple(Y[j] + a * (y[j] - Y[j]) for j in range(3))
    Pn = tuple(Phi[j] + a * (phi[j] - Phi[j]) for j in range(3))
    k = -xp.expm1(-lam * hs)
    v = tuple(Yn[j] - m * Pn[j] for j in range(3))
    num = Pn[0] * v[0] + Pn[1] * v[1] + Pn[2] * v[2]
    den = Pn[0] * Pn[0] + Pn[1] * Pn[1] + Pn[2] * Pn[2] + PHI_FLOOR ** 2
    mn = xp.minimum(xp.maximum(m + k * num / den, m_min), m_max)
    new = (mn, *Yn, *Pn)
    kept = tuple(xp.where(on, x, old) for x, old in zip(new, (m, *Y, *Phi)))
    open_y = tuple(pi0[j] + h * tau[j] + 0.5 * h * beta0[j] for j in range(3))
    open_phi = tuple(-w[j] - 0.5 * h * betaL[j] for j in range(3))
    return (*kept, *open_y, *open_phi, h)


ESTIMATORS = ("gradient", "iv")
# why a nominal model other than the paper's arm refuses payload estimation (Python and the C units say the same)
ESTIMATION_NEEDS_ARM = (f"payload_estimation = true needs the paper's arm as the nominal model (the estimator is "
                        f"written for its {ArmEquations.n} joints)")


def check_estimable(nominal) -> None:
    """Raise :class:`~fmu_plant.arm.InvalidParameterError` (:data:`ESTIMATION_NEEDS_ARM`) unless ``nominal`` is the
    paper's arm (an :class:`~fmu_plant.arm.ArmParams`), the one arm the estimators are written for."""
    if not isinstance(nominal, ArmParams):
        raise InvalidParameterError(ESTIMATION_NEEDS_ARM)


def make_estimator(kind: str, nominal: ArmParams, settings: EstimatorSettings, tau_max, com: bool = False):
    """The estimator ``kind`` (:data:`ESTIMATORS`): :class:`PayloadEstimator` (``gradient``, the mass only)
    or :class:`InstrumentalEstimator` (``iv``; with ``com`` also the first moments)."""
    if kind not in ESTIMATORS:
        raise InvalidParameterError(f"estimator must be one of {ESTIMATORS}, got {kind!r}")
    if com and kind != "iv":
        raise InvalidParameterError("estimate_com needs estimator = 'iv' (the gradient estimator has the mass only)")
    if kind == "gradient":
        return PayloadEstimator(nominal, settings, tau_max)
    return InstrumentalEstimator(nominal, settings, tau_max, com)


class PayloadEstimator:
    """The sampled estimator (see the module docstring), with its state as a flat tuple.

    Parameters
    ----------
    nominal : ArmParams
        The controller's model of the arm; the estimator adds a point mass to it.
    settings : EstimatorSettings
    tau_max : 3 floats
        The actuators' limits, N m: the applied torque is the command clipped to them.
    """

    def __init__(self, nominal: ArmParams, settings: EstimatorSettings, tau_max) -> None:
        self.settings = settings
        self.model = ArmModel(nominal)
        # a unit point mass at the tip is the difference of two models (ArmModel is affine in m_load)
        self._bare = ArmModel(replace(nominal, m_load=0.0, load_model="mass"))
        self._unit = ArmModel(replace(nominal, m_load=1.0, load_model="mass"))
        self.tau_max = tuple(float(t) for t in tau_max)
        self.reset()

    def reset(self) -> None:
        self.state = (self.settings.m_hat0,) + (0.0,) * (STATE_SIZE - 1)

    @property
    def m_hat(self) -> float:
        """The estimate, kg."""
        return self.state[0]

    @property
    def Y(self) -> tuple:
        """The filtered left side of the regression :math:`Y = m_L \\Phi` (3 values, N m)."""
        return self.state[1:4]

    @property
    def Phi(self) -> tuple:
        """The filtered regressor :math:`\\Phi` (3 values, N m/kg)."""
        return self.state[4:7]

    def torque(self, q, a_task, qd=None) -> tuple:
        """:func:`payload_torque` at the current estimate (a point mass: ``qd`` does not enter)."""
        return payload_torque(self.model, q, a_task, self.m_hat)

    def regressor(self, q, qd) -> tuple:
        r"""``(pi_0, beta_0, w, beta_L)`` at one sample (:func:`regressor_terms`), as arrays."""
        return tuple(np.array(v) for v in self._terms(q, qd))

    def _terms(self, q, qd) -> tuple:
        return regressor_terms(self.model, self._bare, self._unit, tuple(float(v) for v in q),
                               tuple(float(v) for v in qd))

    def applied(self, tau) -> tuple:
        """The torque the actuators deliver for the command ``tau`` (:func:`applied_torque`)."""
        return applied_torque(MATH, tuple(float(t) for t in tau), self.tau_max)

    def update(self, q, qd, tau_applied, h: float) -> None:
        """Close the sample that ended now (at ``q, qd``), update the estimate, and open the
        next one, over which ``tau_applied`` is held for ``h`` seconds (:func:`gradient_step`)."""
        s = self.settings
        meas = (*self._terms(q, qd), tuple(float(t) for t in tau_applied), float(h))
        self.state = gradient_step(MATH, self.state, meas, (s.bandwidth, s.regressor_bandwidth, s.m_min, s.m_max))

    def get_state(self) -> tuple:
        """``(m_hat, Y[3], Phi[3], open y[3], open phi[3], h of the open sample or 0)``: 14 floats."""
        return self.state

    def set_state(self, state) -> None:
        v = tuple(float(x) for x in state)
        if len(v) != STATE_SIZE:
            raise InvalidParameterError(f"estimator state must have {STATE_SIZE} entries, got {len(v)}")
        self.state = v


class PayloadCompensated:
    r"""Any controller core whose torque is a nominal-model law, with the payload estimate added.

    The task acceleration the wrapped law commands is recovered from its torque through
    the nominal model, :math:`a = J M_0^{-1}(\tau - V\dot q - n - g) + \dot J \dot q`
    (for eq. 7 this is ``u``), and :func:`payload_torque` at that acceleration is added:
    the same estimator for another law (the joint-space computed torque of the comparison).
    The interface is the wrapped core's: ``output``, ``advance``, ``last``; the estimator is
    updated with the inputs of the latest ``output`` (zero-delay use, as ``simulate_direct()``).
    """

    def __init__(self, core, estimator: PayloadEstimator) -> None:
        self.core, self.estimator = core, estimator
        self.last = None

    def output(self, q, qd, p_ref, v_ref, a_ref):
        out = self.core.output(q, qd, p_ref, v_ref, a_ref)
        m = self.estimator.model
        a = m.jacobian(q) @ m.forward_dynamics(q, qd, out.tau) + m.jdot_qd(q, qd)
        tau = tuple(t + d for t, d in zip(out.tau, self.estimator.torque(q, a)))
        sat = any(abs(t) > lim for t, lim in zip(tau, self.estimator.tau_max))
        self.core.last = self.last = replace(out, tau=tau, saturated=sat)
        self._measured = (tuple(q), tuple(qd))
        return self.last

    def advance(self, h: float, tau=None) -> bool:
        """Update the estimate with the torque applied over the sample (``tau``, the command the plant
        received; None: the last output's) and advance the wrapped core; the state changed (True)."""
        q, qd = self._measured
        self.estimator.update(q, qd, self.estimator.applied(self.last.tau if tau is None else tau), h)
        self.core.advance(h)
        return True


# ---------------------------------------------------------------------------- instrumental variables
#
# The estimator of ``estimator = "iv"``: mass and, with ``estimate_com``, the first moments of a rigid
# payload, from the same momentum balance, by instrumental variables with exponential forgetting.
# Everything below is straight-line arithmetic on floats against an ArrayNamespace (no branch on a
# value): the tracer of fmu_plant.kernel can turn it into C as it does the plant's step.

PAYLOAD_PARAMETERS = {False: ("m",), True: ("m", "s_x", "s_z")}   # estimate_com -> the estimated parameters
COM_BOUND = 0.5          # |c| <= COM_BOUND l3 for the reported centre of mass (the first moments are not bounded)


class CoefficientModel(ArmModel):
    """The arm's equations with given coefficients: ``payload_coefficients`` of one unit payload parameter
    (a column of the regressor: its inertia, Coriolis and gravity terms), no friction. The vector methods of
    :class:`~fmu_plant.arm.ArmModel` (``mass_matrix``, ``gravity``, ...) work on it."""

    def __init__(self, nominal: ArmParams, inertial: tuple, weight: tuple) -> None:
        self.params = nominal
        (self.A0, self.A2, self.A3, self.J22, self.J33, self.J23, self.G2, self.G3, self.J23s, self.P3,
         self.G3s) = payload_coefficients(inertial, weight, nominal.l2, nominal.l3, nominal.g)
        self.U0 = 0.0
        self.l2, self.l3, self.h0 = nominal.l2, nominal.l3, nominal.h0
        self.friction = (0.0, 0.0, 0.0)
        self.tau_max = nominal.tau_max
        self._pack()


def parameter_columns(nominal: ArmParams, names) -> tuple:
    """One :class:`CoefficientModel` per payload parameter in ``names`` (``m``: a unit point mass at the
    tip; ``s_x``, ``s_z``: a unit first moment along the tip frame's x or z, no mass, no second moment)."""
    unit = {"m": ((1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
            "s_x": ((0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
            "s_z": ((0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
            "T_xx": ((0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            "T_zz": ((0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0)),
            "T_xz": ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))}
    return tuple(CoefficientModel(nominal, *unit[n]) for n in names)


def momentum_terms(model: ArmEquations, q2, q3, w1, w2, w3, S) -> tuple:
    r"""``(pi, beta, grav)`` of ``model`` at one sample, 3 values each: the momentum :math:`\pi = M \dot q`,
    its rate without torque :math:`\beta = \partial T / \partial q - g - V \dot q` (eq. M of the module
    docstring) and the gravity torque :math:`g(q)`, from :meth:`ArmEquations.dynamics_terms` alone: with
    the velocities ``(w1, 0, 0)`` its Coriolis terms are :math:`-\tfrac12 \partial_k M_{11} \dot q_1^2`,
    with ``(0, w2, 0)`` :math:`n_3 = -\tfrac12 \partial_3 M_{22} \dot q_2^2`, and with ``(0, 0, 1)``
    :math:`n_2 = \partial_3 M_{23}` (the only entries of :math:`\partial M` there are)."""
    m11, m22, m23, m33, _, h2a, h3a, g2, g3 = model.dynamics_terms(q2, q3, w1, 0.0, 0.0, S)
    h3b = model.dynamics_terms(q2, q3, 0.0, w2, 0.0, S)[6]
    d3m23 = model.dynamics_terms(q2, q3, 0.0, 0.0, 1.0, S)[5]
    f1, f2, f3 = model.friction
    pi = (m11 * w1, m22 * w2 + m23 * w3, m23 * w2 + m33 * w3)
    beta = (-f1 * w1, -h2a - g2 - f2 * w2, (d3m23 * w2 * w3 - h3a - h3b) - g3 - f3 * w3)
    return pi, beta, (0.0, g2, g3)


def solve_regularised(R: tuple, r: tuple, rho: tuple, prior: tuple) -> tuple:
    r"""``(R + D)^{-1} (r + D prior)`` with ``D = diag(rho)``, for a 1x1 or 3x3 ``R`` (row-major), by
    Cramer's rule: straight-line arithmetic (``rho > 0`` keeps a direction without information at ``prior``)."""
    if len(r) == 1:
        return ((r[0] + rho[0] * prior[0]) / (R[0] + rho[0]),)
    a, b, c, d, e, f, g, h, i = R
    a, e, i = a + rho[0], e + rho[1], i + rho[2]
    x, y, z = (r[0] + rho[0] * prior[0], r[1] + rho[1] * prior[1], r[2] + rho[2] * prior[2])
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    return ((A * x + (c * h - b * i) * y + (b * f - c * e) * z) / det,
            (B * x + (a * i - c * g) * y + (c * d - a * f) * z) / det,
            (C * x + (b * g - a * h) * y + (a * e - b * d) * z) / det)


def iv_step(xp: ArrayNamespace, state: tuple, meas: tuple, gains: tuple, bounds: tuple) -> tuple:
    r"""One sample of the instrumental-variable estimator: close the sample that ended at ``meas``, update
    the estimate, open the next one. Straight-line arithmetic on ``xp`` (``p`` parameters, 1 or 3).

    ``state = (theta[p], Y[3], Phi[3p], Z[3p], R[p*p], r[p], open_y[3], open_phi[3p], started, h)``, with
    ``estimate_com`` followed by ``(PhiT[9], rT[3p], open_phiT[9])``;
    ``meas = (pi0[3], beta0[3], w[3p], betaL[3p], gL[3p], tau[3], h, wT[9], betaT[9])``: the nominal model's
    momentum and rate (:func:`momentum_terms`), each column's momentum, rate and gravity, the torque held
    over the next sample, and (``estimate_com``) the momentum and rate of the three second moments
    ``T_xx, T_zz, T_xz`` about the tip. ``gains = (a_f, a_m, rho[p])``: the filter's and the forgetting's
    :math:`1 - e^{-\lambda h}` and the regularisation per parameter; ``bounds = (m_min, m_max)``.

    The second moments are not estimated: they are those of a point mass at the estimated centre of
    mass, :math:`\hat T = \hat s \hat s^T / \hat m`, moved to the known side of the regression
    (:math:`r - r_T \hat T`, with :math:`r_T` the forgetting average of :math:`Z^T \Phi_T`).

    The integrated balance :math:`y_k = \varphi_k \theta` (3 equations) passes the filter of bandwidth
    :math:`\lambda_f` on both sides (:math:`Y, \Phi`); the instrument :math:`Z` is the same filter on the
    columns' gravity torques :math:`g_L(q)`, a function of the measured angles only. Then
    :math:`R \leftarrow R + a_m (Z^T \Phi - R)`, :math:`r \leftarrow r + a_m (Z^T Y - r)` and
    :math:`\hat\theta = (R + \rho I)^{-1} (r + \rho \hat\theta^-)`, the mass clipped to its bounds.
    """
    pi0, beta0, w, betaL, gL, tau, h = meas[:7]
    a_f, a_m, rho = gains
    p = len(w) // 3
    n0 = 11 * p + p * p + 8               # the state of the mass and first moments
    theta = state[:p]
    Y = state[p:p + 3]
    k = p + 3
    Phi, Z, R = state[k:k + 3 * p], state[k + 3 * p:k + 6 * p], state[k + 6 * p:k + 6 * p + p * p]
    k += 6 * p + p * p
    r, open_y, open_phi = state[k:k + p], state[k + p:k + p + 3], state[k + p + 3:k + 4 * p + 3]
    started = state[k + 4 * p + 3]
    hs = state[k + 4 * p + 4]       # the open sample's length (0 before the first)
    on = started                    # 1.0 once a sample is open: the update below counts, 0.0 before
    inv_h = 1.0 / xp.where(on > 0.0, hs, 1.0)
    # close the sample: y and phi per unit time (row j of phi: column i at 3 i + j)
    y = tuple((open_y[j] + 0.5 * hs * beta0[j] - pi0[j]) * inv_h for j in range(3))
    phi = tuple((open_phi[n] + w[n] - 0.5 * hs * betaL[n]) * inv_h for n in range(3 * p))
    af = a_f * on
    am = a_m * on
    Y = tuple(Y[j] + af * (y[j] - Y[j]) for j in range(3))
    Phi = tuple(Phi[n] + af * (phi[n] - Phi[n]) for n in range(3 * p))
    Z = tuple(Z[n] + af * (gL[n] - Z[n]) for n in range(3 * p))
    ZtPhi = tuple(sum(Z[3 * i + j] * Phi[3 * l + j] for j in range(3)) for i in range(p) for l in range(p))
    ZtY = tuple(sum(Z[3 * i + j] * Y[j] for j in range(3)) for i in range(p))
    R = tuple(R[n] + am * (ZtPhi[n] - R[n]) for n in range(p * p))
    r = tuple(r[i] + am * (ZtY[i] - r[i]) for i in range(p))
    known = r
    tail = ()
    if p == 3:                      # the second moments of a point mass at the estimated centre of mass
        wT, betaT = meas[7], meas[8]
        PhiT, rT, open_phiT = state[n0:n0 + 9], state[n0 + 9:n0 + 18], state[n0 + 18:n0 + 27]
        phiT = tuple((open_phiT[n] + wT[n] - 0.5 * hs * betaT[n]) * inv_h for n in range(9))
        PhiT = tuple(PhiT[n] + af * (phiT[n] - PhiT[n]) for n in range(9))
        ZtPhiT = tuple(sum(Z[3 * i + j] * PhiT[3 * l + j] for j in range(3)) for i in range(3) for l in range(3))
        rT = tuple(rT[n] + am * (ZtPhiT[n] - rT[n]) for n in range(9))
        m, sx, sz = theta
        inv_m = 1.0 / xp.where(m > 0.0, m, 1.0) * xp.where(m > 0.0, 1.0, 0.0)
        T = (sx * sx * inv_m, sz * sz * inv_m, sx * sz * inv_m)
        known = tuple(r[i] - (rT[3 * i] * T[0] + rT[3 * i + 1] * T[1] + rT[3 * i + 2] * T[2]) for i in range(3))
        open_phiT = tuple(-wT[n] - 0.5 * h * betaT[n] for n in range(9))
        tail = (*PhiT, *rT, *open_phiT)
    est = solve_regularised(R, known, rho, theta)
    m_min, m_max = bounds
    new = (xp.clip(est[0], m_min, m_max), *est[1:])
    theta = tuple(xp.where(on > 0.0, new[i], theta[i]) for i in range(p))
    # open the next sample, over which tau is held for h
    open_y = tuple(pi0[j] + h * tau[j] + 0.5 * h * beta0[j] for j in range(3))
    open_phi = tuple(-w[n] - 0.5 * h * betaL[n] for n in range(3 * p))
    return (*theta, *Y, *Phi, *Z, *R, *r, *open_y, *open_phi, 1.0, h, *tail)


class InstrumentalEstimator:
    """The payload estimator of ``estimator = "iv"`` (:func:`iv_step`), with the interface of
    :class:`PayloadEstimator` (``m_hat``, ``torque``, ``applied``, ``update``, ``get_state``, ``set_state``).

    Parameters
    ----------
    nominal : ArmParams
        The controller's model of the arm; the payload is added to it.
    settings : EstimatorSettings
        ``bandwidth`` is the forgetting rate :math:`\\lambda_m`, ``regressor_bandwidth`` the filter's.
    tau_max : 3 floats
        The actuators' limits, N m.
    com : bool
        Also estimate the first moments :math:`m c_x, m c_z` (else the mass at the tip only).
    """

    RHO = 1.0                # the regularisation, (N m/kg)^2: a direction with less information than this stays put
    COM_PRIOR = 0.1          # m: the first moments' regularisation is RHO / COM_PRIOR^2 (a point mass is preferred
    #                          where the data cannot tell a mass from a moment, e.g. at rest)

    def __init__(self, nominal: ArmParams, settings: EstimatorSettings, tau_max, com: bool = False) -> None:
        self.settings = settings
        self.model = ArmModel(nominal)
        self.names = PAYLOAD_PARAMETERS[bool(com)]
        self.columns = parameter_columns(nominal, self.names)
        self.tau_max = tuple(float(t) for t in tau_max)
        self.p = len(self.names)
        self.state_size = 11 * self.p + self.p * self.p + 8 + (27 if com else 0)   # see iv_step
        self.second = parameter_columns(nominal, ("T_xx", "T_zz", "T_xz")) if com else ()
        self.rho = (self.RHO,) + (self.RHO / self.COM_PRIOR ** 2,) * (self.p - 1)
        self.reset()

    def reset(self) -> None:
        p = self.p
        theta = (self.settings.m_hat0,) + (0.0,) * (p - 1)
        self.state = theta + (0.0,) * (self.state_size - p)

    @property
    def theta(self) -> tuple:
        """The estimated parameters (``m`` in kg, then ``s_x, s_z`` in kg m with ``estimate_com``)."""
        return self.state[:self.p]

    @property
    def m_hat(self) -> float:
        return self.state[0]

    def com_hat(self) -> tuple:
        """The estimated centre of mass in the tip frame, m: ``s / m`` (0 without ``estimate_com`` or mass),
        each entry clipped to ``+-COM_BOUND l3``."""
        if self.p == 1:
            return (0.0, 0.0, 0.0)
        m, sx, sz = self.theta
        lim = COM_BOUND * self.model.l3
        inv = 1.0 / MATH.where(m > 0.0, m, 1.0)
        return (MATH.clip(sx * inv, -lim, lim), 0.0, MATH.clip(sz * inv, -lim, lim))

    def applied(self, tau) -> tuple:
        """The torque the actuators deliver for the command ``tau`` (clipped to ``+-tau_max``)."""
        return tuple(MATH.clip(float(t), -m, m) for t, m in zip(tau, self.tau_max))

    def torque(self, q, a_task, qd=(0.0, 0.0, 0.0)) -> tuple:
        r"""The payload's joint torque at the estimate, for the joint acceleration that gives the task
        acceleration ``a_task``: :math:`\sum_i \hat\theta_i (M_i \ddot q + n_i + g_i)` with
        :math:`\ddot q = J^{-1}(a - \dot J \dot q)` (for the mass alone :math:`\hat m J^T (a + g e_z)`)."""
        m = self.model
        q1, q2, q3 = q
        w1, w2, w3 = qd
        S = m.shape(q1, q2, q3)
        k = m.kinematics(S, w1, w2, w3)
        a1, a2, a3 = m.jacobian_solve(S, a_task[0] - k[6], a_task[1] - k[7], a_task[2] - k[8])
        t1 = t2 = t3 = 0.0
        pairs = list(zip(self.theta, self.columns))
        if self.second:
            m, sx, sz = self.theta
            inv_m = 1.0 / MATH.where(m > 0.0, m, 1.0) * MATH.where(m > 0.0, 1.0, 0.0)
            pairs += zip((sx * sx * inv_m, sz * sz * inv_m, sx * sz * inv_m), self.second)
        for th, col in pairs:
            c1, c2, c3 = col.joint_torque(q2, q3, w1, w2, w3, a1, a2, a3, S)
            t1, t2, t3 = t1 + th * c1, t2 + th * c2, t3 + th * c3
        return t1, t2, t3

    def measurement(self, q, qd, tau_applied, h) -> tuple:
        """The ``meas`` of :func:`iv_step` at one sample."""
        q1, q2, q3 = (float(v) for v in q)
        w1, w2, w3 = (float(v) for v in qd)
        S = self.model.shape(q1, q2, q3)
        pi0, beta0, _ = momentum_terms(self.model, q2, q3, w1, w2, w3, S)
        w, bL, gL, wT, bT = [], [], [], [], []
        for col in self.columns:
            pi, beta, g = momentum_terms(col, q2, q3, w1, w2, w3, S)
            w += pi
            bL += beta
            gL += g
        for col in self.second:
            pi, beta, _ = momentum_terms(col, q2, q3, w1, w2, w3, S)
            wT += pi
            bT += beta
        return (pi0, beta0, tuple(w), tuple(bL), tuple(gL), tuple(float(t) for t in tau_applied), float(h),
                tuple(wT), tuple(bT))

    def update(self, q, qd, tau_applied, h: float) -> None:
        """Close the sample that ended now (at ``q, qd``), update the estimate, and open the next one,
        over which ``tau_applied`` is held for ``h`` seconds."""
        s = self.settings
        hs = self.state[11 * self.p + self.p * self.p + 7]
        a_f = -math.expm1(-s.regressor_bandwidth * hs)
        a_m = -math.expm1(-s.bandwidth * hs)
        self.state = iv_step(MATH, self.state, self.measurement(q, qd, tau_applied, h), (a_f, a_m, self.rho),
                             (s.m_min, s.m_max))

    def get_state(self) -> tuple:
        return self.state

    def set_state(self, state) -> None:
        v = tuple(float(x) for x in state)
        if len(v) != self.state_size:
            raise InvalidParameterError(f"estimator state must have {self.state_size} entries, got {len(v)}")
        self.state = v
