r"""Kinematics and rigid-body dynamics of the 3-joint arm of the paper's Section 4.

This module is the *one* definition of the arm. It serves the plant FMU, the
controller's nominal model (an :class:`ArmModel` built from the controller's own
parameters) and the direct simulation.

Conventions
-----------
* Base frame: x, y horizontal, z up. The waist joint ``q1`` turns about z.
* ``q2`` is the shoulder angle, the elevation of link 2 above the horizontal.
* ``q3`` is the elbow angle, link 3 relative to link 2; link 3's absolute
  elevation is ``q2 + q3`` (the paper's ``omega_3 = qd2 + qd3``).
* ``tau`` are the joint torques. The paper's generalised forces on the absolute
  angles are ``sigma = (tau1, tau2 - tau3, tau3)``.

Lagrangian
----------
Link ``i`` (i = 2, 3) has mass ``m_i``, length ``l_i``, centre of mass at
``lc_i`` along the link and principal inertias at its centre of mass
``(Ia_i, Ip_i, In_i)``: about the link's long axis, about the axis normal to the
link inside the vertical plane of the arm, and about the joint axis (normal to
that plane). A payload at the tip of link 3 is either a point mass (``mass``)
or only its weight, a constant downward force at the tip (``weight``).
The kinetic energy ``T = 1/2 qd^T M(q) qd`` and the potential
``U = G2 sin q2 + G3 sin(q2+q3)`` (plus a constant) give, with

.. math::

    A_0 &= I_1 + I_{a2} + I_{a3}, \quad
    A_2 = m_2 l_{c2}^2 + I_{p2} - I_{a2} + \bar m_3 l_2^2, \quad
    A_3 = m_3 l_{c3}^2 + I_{p3} - I_{a3} + m_L l_3^2 \\
    J_{22} &= m_2 l_{c2}^2 + I_{n2} + \bar m_3 l_2^2, \quad
    J_{33} = m_3 l_{c3}^2 + I_{n3} + m_L l_3^2, \quad
    J_{23} = (m_3 l_{c3} + m_L l_3) l_2 \\
    G_2 &= (m_2 l_{c2} + (m_3 + m_W) l_2) g, \quad G_3 = (m_3 l_{c3} + m_W l_3) g

(:math:`\bar m_3 = m_3 + m_L`; :math:`m_L` is the payload's inertial mass, zero
in ``weight`` mode; :math:`m_W` its gravitational mass), the inertia matrix in
joint coordinates

.. math::

    M_{11} = A_0 + A_2 C_2^2 + A_3 C_{23}^2 + 2 J_{23} C_2 C_{23}, \quad
    M_{22} = J_{22} + J_{33} + 2 J_{23} C_3, \quad
    M_{23} = J_{33} + J_{23} C_3, \quad M_{33} = J_{33}

(all other entries zero), gravity ``g(q) = dU/dq`` and Coriolis/centrifugal
torques from the Christoffel symbols of ``M``. For slender links
(``Ia = 0``, ``Ip = In``) ``A_2 = J22`` and ``A_3 = J33``: this is the paper's
printed form after its typos are corrected (see ``docs/model.md``).

The model object is constant; every function is stateless (Pinocchio's split
between a model and the working data). Hot paths use plain floats: the arm has
three joints, and numpy's per-call overhead would dominate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Sequence

import numpy as np

from fmu_common.errors import InvalidInputError, InvalidParameterError, SingularPoseError, UnreachablePoseError

__all__ = [
    "ArmParams",
    "ArmModel",
    "InvalidParameterError",
    "SingularPoseError",
    "UnreachablePoseError",
    "InvalidInputError",
    "check_inputs",
    "slender_rod_inertia",
]

LOAD_MODELS = ("mass", "weight")


def check_inputs(name: str, values) -> tuple[float, ...]:
    """Return ``values`` as floats, raising :class:`InvalidInputError` naming a non-finite entry."""
    out = tuple(map(float, values))
    for i, v in enumerate(out):
        if v - v != 0.0:                      # NaN or +-inf
            raise InvalidInputError(f"input {name}[{i + 1}] = {v!r} is not finite")
    return out


def slender_rod_inertia(m: float, l: float) -> tuple[float, float, float]:
    """Principal inertias ``(Ia, Ip, In)`` of a uniform slender rod at its centre."""
    i = m * l * l / 12.0
    return (0.0, i, i)


def _check_finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {v!r}")
    return v


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the arm (SI units).

    Defaults are the project's default geometry, which reproduces the
    paper's figures: uniform slender links of 0.8 m, m2 = 25 kg, m3 = 20 kg,
    waist inertia 3 kg m^2, shoulder 0.8 m above the base, no friction.

    Parameters
    ----------
    I1 : float
        Inertia of the waist (link 1 and everything turning with it except
        links 2, 3) about the vertical axis, kg m^2.
    h0 : float
        Height of the shoulder axis above the base, m.
    m2, m3 : float
        Link masses, kg.
    l2, l3 : float
        Link lengths (joint axis to joint axis, elbow to tip), m.
    lc2, lc3 : float or None
        Distance of each link's centre of mass from its proximal joint, m;
        ``None`` means ``l/2``.
    I2, I3 : tuple of 3 floats or None
        Principal inertias ``(Ia, Ip, In)`` at the link's centre of mass, kg m^2;
        ``None`` means a uniform slender rod.
    friction : tuple of 3 floats
        Viscous friction coefficients of the joints (the diagonal of V), N m s/rad.
    g : float
        Gravitational acceleration, m/s^2.
    m_load : float
        Payload at the tip of link 3, kg.
    load_model : {"mass", "weight"}
        ``mass``: a point mass with weight and inertia. ``weight``: its weight
        only, a constant downward force ``m_load * g`` at the tip.
    tau_max : tuple of 3 floats
        Actuator torque limits, N m (the plant saturates at +-tau_max).
    """

    I1: float = 3.0
    h0: float = 0.8
    m2: float = 25.0
    m3: float = 20.0
    l2: float = 0.8
    l3: float = 0.8
    lc2: float | None = None
    lc3: float | None = None
    I2: tuple[float, float, float] | None = None
    I3: tuple[float, float, float] | None = None
    friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    g: float = 9.81
    m_load: float = 0.0
    load_model: str = "mass"
    tau_max: tuple[float, float, float] = (500.0, 500.0, 500.0)

    def __post_init__(self) -> None:
        s = object.__setattr__
        for name in ("I1", "h0", "m2", "m3", "l2", "l3", "g", "m_load"):
            s(self, name, _check_finite(name, getattr(self, name)))
        for name in ("m2", "m3", "l2", "l3", "I1"):
            if getattr(self, name) <= 0.0:
                raise InvalidParameterError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.m_load < 0.0:
            raise InvalidParameterError(f"m_load must be >= 0, got {self.m_load!r}")
        if self.g < 0.0:
            raise InvalidParameterError(f"g must be >= 0, got {self.g!r}")
        if self.load_model not in LOAD_MODELS:
            raise InvalidParameterError(
                f"load_model must be one of {LOAD_MODELS}, got {self.load_model!r}")
        for name, link in (("lc2", "l2"), ("lc3", "l3")):
            v = getattr(self, name)
            s(self, name, getattr(self, link) / 2.0 if v is None else _check_finite(name, v))
        for name, m, l in (("I2", self.m2, self.l2), ("I3", self.m3, self.l3)):
            v = getattr(self, name)
            if v is None:
                v = slender_rod_inertia(m, l)
            v = _vec3(name, v)
            if min(v) < 0.0:
                raise InvalidParameterError(f"{name} principal inertias must be >= 0, got {v}")
            a, p, n = v
            # triangle inequality of principal moments: a physical rigid body
            tol = 1e-12 * max(1.0, a + p + n)
            if a + p < n - tol or p + n < a - tol or n + a < p - tol:
                raise InvalidParameterError(
                    f"{name} = {v} violates the triangle inequality of principal inertias")
            s(self, name, v)
        fr = _vec3("friction", self.friction)
        if min(fr) < 0.0:
            raise InvalidParameterError(f"friction coefficients must be >= 0, got {fr}")
        s(self, "friction", fr)
        tm = _vec3("tau_max", self.tau_max)
        if min(tm) <= 0.0:
            raise InvalidParameterError(f"tau_max must be > 0, got {tm}")
        s(self, "tau_max", tm)

    def with_updates(self, **changes) -> "ArmParams":
        """A copy with some fields changed (validated again)."""
        return checked_replace(self, "arm", changes)


def checked_replace(obj, what: str, changes: dict):
    """``dataclasses.replace`` that names an unknown field (``what``: "arm", "controller", ...)."""
    names = {f.name for f in fields(obj)}
    for k in changes:
        if k not in names:
            raise InvalidParameterError(f"unknown {what} parameter {k!r}; known: {sorted(names)}")
    return replace(obj, **changes)


def _vec3(name: str, v) -> tuple[float, float, float]:
    try:
        seq = [float(x) for x in (v if isinstance(v, (list, tuple, np.ndarray)) else [v] * 3)]
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be 3 real numbers, got {v!r}") from None
    if len(seq) != 3:
        raise InvalidParameterError(f"{name} must have 3 entries, got {len(seq)}: {v!r}")
    for i, x in enumerate(seq):
        if not math.isfinite(x):
            raise InvalidParameterError(f"{name}[{i + 1}] must be finite, got {x!r}")
    return (seq[0], seq[1], seq[2])


@dataclass(frozen=True)
class PaperCoefficients:
    """The paper's lumped coefficients (Section 4) for slender links.

    ``J11, J22, J33, J23`` are the moments of inertia and ``M2, M3`` the
    gravity coefficients of the paper's absolute-angle model. ``A0, A2, A3``
    are the coefficients of M11; for slender links ``A0 = J11``,
    ``A2 = J22`` and ``A3 = J33``.
    """

    J11: float
    J22: float
    J33: float
    J23: float
    M2: float
    M3: float
    A0: float
    A2: float
    A3: float


class ArmModel:
    """The arm's kinematics and dynamics for one parameter set (constant).

    All methods are pure functions of their arguments and the constant
    coefficients computed here once.
    """

    def __init__(self, params: ArmParams | None = None) -> None:
        self.params = p = params if params is not None else ArmParams()
        mL = p.m_load if p.load_model == "mass" else 0.0   # inertial mass of the payload
        mW = p.m_load                                       # gravitational mass of the payload
        Ia2, Ip2, In2 = p.I2
        Ia3, Ip3, In3 = p.I3
        m3b = p.m3 + mL
        self.A0 = p.I1 + Ia2 + Ia3
        self.A2 = p.m2 * p.lc2 ** 2 + Ip2 - Ia2 + m3b * p.l2 ** 2
        self.A3 = p.m3 * p.lc3 ** 2 + Ip3 - Ia3 + mL * p.l3 ** 2
        self.J22 = p.m2 * p.lc2 ** 2 + In2 + m3b * p.l2 ** 2
        self.J33 = p.m3 * p.lc3 ** 2 + In3 + mL * p.l3 ** 2
        self.J23 = (p.m3 * p.lc3 + mL * p.l3) * p.l2
        self.G2 = (p.m2 * p.lc2 + (p.m3 + mW) * p.l2) * p.g
        self.G3 = (p.m3 * p.lc3 + mW * p.l3) * p.g
        # constant part of the potential (the shoulder's height)
        self.U0 = (p.m2 + p.m3 + mW) * p.g * p.h0
        self.l2, self.l3, self.h0 = p.l2, p.l3, p.h0
        self.friction = p.friction
        self.tau_max = p.tau_max

    def __repr__(self) -> str:
        return f"ArmModel({self.params!r})"

    # ------------------------------------------------------------------ paper form
    def paper_coefficients(self) -> PaperCoefficients:
        """The paper's ``J11 .. M3`` for these parameters (exact for slender links)."""
        return PaperCoefficients(J11=self.A0, J22=self.J22, J33=self.J33, J23=self.J23,
                                 M2=self.G2, M3=self.G3, A0=self.A0, A2=self.A2, A3=self.A3)

    # ------------------------------------------------------------------ kinematics
    def tip_position(self, q: Sequence[float]) -> np.ndarray:
        """Tip position ``p(q)`` in base coordinates (x, y, z), m."""
        return np.array(self._p(q[0], q[1], q[2]))

    def _p(self, q1, q2, q3):
        r = self.l2 * math.cos(q2) + self.l3 * math.cos(q2 + q3)
        z = self.h0 + self.l2 * math.sin(q2) + self.l3 * math.sin(q2 + q3)
        return (r * math.cos(q1), r * math.sin(q1), z)

    def jacobian(self, q: Sequence[float]) -> np.ndarray:
        """Tip Jacobian ``J = dp/dq`` (3x3)."""
        c1, s1 = math.cos(q[0]), math.sin(q[0])
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        r = self.l2 * c2 + self.l3 * c23
        a = -self.l2 * s2 - self.l3 * s23       # dr/dq2
        b = -self.l3 * s23                       # dr/dq3
        return np.array([[-r * s1, a * c1, b * c1],
                         [r * c1, a * s1, b * s1],
                         [0.0, r, self.l3 * c23]])

    def jacobian_det(self, q: Sequence[float]) -> float:
        """``det J = -r l2 l3 sin q3`` with ``r`` the tip's distance from the waist axis."""
        r = self.l2 * math.cos(q[1]) + self.l3 * math.cos(q[1] + q[2])
        return -r * self.l2 * self.l3 * math.sin(q[2])

    def jdot_qd(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """The velocity product ``Jdot(q, qd) qd`` (the tip's acceleration at zero qdd)."""
        return np.array(self._jdqd(q[0], q[1], q[2], qd[0], qd[1], qd[2]))

    def _jdqd(self, q1, q2, q3, w1, w2, w3):
        c1, s1 = math.cos(q1), math.sin(q1)
        c2, s2 = math.cos(q2), math.sin(q2)
        c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
        l2, l3 = self.l2, self.l3
        w23 = w2 + w3
        r = l2 * c2 + l3 * c23
        rd = -l2 * s2 * w2 - l3 * s23 * w23
        rdd = -l2 * c2 * w2 * w2 - l3 * c23 * w23 * w23 - r * w1 * w1
        ephi = 2.0 * rd * w1
        zdd = -l2 * s2 * w2 * w2 - l3 * s23 * w23 * w23
        return (rdd * c1 - ephi * s1, rdd * s1 + ephi * c1, zdd)

    def tip_velocity(self, q, qd) -> np.ndarray:
        """Tip velocity ``J(q) qd``, m/s."""
        return np.array(self._v(q[0], q[1], q[2], qd[0], qd[1], qd[2]))

    def _v(self, q1, q2, q3, w1, w2, w3):
        c1, s1 = math.cos(q1), math.sin(q1)
        c2, s2 = math.cos(q2), math.sin(q2)
        c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
        r = self.l2 * c2 + self.l3 * c23
        rd = -self.l2 * s2 * w2 - self.l3 * s23 * (w2 + w3)        # dr/dt
        zd = r * w2 + self.l3 * c23 * w3                          # dz/dt
        return rd * c1 - r * w1 * s1, rd * s1 + r * w1 * c1, zd

    def check_singularity(self, q: Sequence[float], tol: float = 1e-3) -> None:
        """Raise :class:`SingularPoseError` if ``J(q)`` is within ``tol`` of singular.

        The two singularities are the tip on the waist axis (``r = 0``) and a
        straight or folded elbow (``sin q3 = 0``); ``tol`` bounds ``r / (l2 + l3)``
        and ``|sin q3|``.
        """
        _check_pose(self, q[0], q[1], q[2], tol)

    def solve_jacobian(self, q: Sequence[float], w: Sequence[float], tol: float = 1e-3) -> np.ndarray:
        """Solve ``J(q) x = w`` in closed form (raises near a singular pose)."""
        return np.array(_jsolve(self, q[0], q[1], q[2], w[0], w[1], w[2], tol))

    def inverse_kinematics(self, p: Sequence[float], elbow: str = "up") -> np.ndarray:
        """Joint angles that put the tip at ``p`` (closed form).

        Parameters
        ----------
        p : 3 floats
            Tip position in base coordinates, m.
        elbow : {"up", "down"}
            ``up``: the elbow lies above the shoulder-tip line (``q3 < 0``);
            ``down``: below it (``q3 > 0``).
        """
        if elbow not in ("up", "down"):
            raise InvalidParameterError(f"elbow must be 'up' or 'down', got {elbow!r}")
        x, y, z = (float(v) for v in p)
        r = math.hypot(x, y)
        if r < 1e-12:
            raise SingularPoseError(f"p = {tuple(p)} lies on the waist axis: q1 is undefined")
        zz = z - self.h0
        d2 = r * r + zz * zz
        c3 = (d2 - self.l2 ** 2 - self.l3 ** 2) / (2.0 * self.l2 * self.l3)
        if not -1.0 <= c3 <= 1.0:
            raise UnreachablePoseError(
                f"p = {tuple(p)} is at distance {math.sqrt(d2):.6g} m from the shoulder; "
                f"the arm reaches [{abs(self.l2 - self.l3):.6g}, {self.l2 + self.l3:.6g}] m")
        q3 = math.acos(c3) * (1.0 if elbow == "down" else -1.0)
        q2 = math.atan2(zz, r) - math.atan2(self.l3 * math.sin(q3), self.l2 + self.l3 * math.cos(q3))
        return np.array([math.atan2(y, x), q2, q3])

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` (3x3, symmetric positive definite)."""
        m11, m22, m23, m33 = self._mass(q[1], q[2])
        return np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])

    def _mass(self, q2, q3):
        c2, c23, c3 = math.cos(q2), math.cos(q2 + q3), math.cos(q3)
        m11 = self.A0 + self.A2 * c2 * c2 + self.A3 * c23 * c23 + 2.0 * self.J23 * c2 * c23
        m22 = self.J22 + self.J33 + 2.0 * self.J23 * c3
        m23 = self.J33 + self.J23 * c3
        return m11, m22, m23, self.J33

    def mass_matrix_derivatives(self, q: Sequence[float]) -> np.ndarray:
        """``dM[i, j, k] = dM_ij / dq_k`` (3x3x3)."""
        q2, q3 = q[1], q[2]
        s2, c2 = math.sin(q2), math.cos(q2)
        s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
        s3 = math.sin(q3)
        d = np.zeros((3, 3, 3))
        d[0, 0, 1] = (-2.0 * self.A2 * s2 * c2 - 2.0 * self.A3 * s23 * c23
                      - 2.0 * self.J23 * (s2 * c23 + c2 * s23))
        d[0, 0, 2] = -2.0 * self.A3 * s23 * c23 - 2.0 * self.J23 * c2 * s23
        d[1, 1, 2] = -2.0 * self.J23 * s3
        d[1, 2, 2] = d[2, 1, 2] = -self.J23 * s3
        return d

    def coriolis_matrix(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        r"""Coriolis/centrifugal matrix from the Christoffel symbols of M.

        .. math:: C_{ij} = \sum_k \tfrac12 (\partial_k M_{ij} + \partial_j M_{ik}
                  - \partial_i M_{jk}) \dot q_k

        With this choice ``Mdot - 2C`` is skew-symmetric.
        """
        d = self.mass_matrix_derivatives(q)
        gamma = 0.5 * (d + d.transpose(0, 2, 1) - d.transpose(2, 0, 1))
        return gamma @ np.asarray(qd, dtype=float)

    def coriolis(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis and centrifugal torques ``n(q, qd) = C(q, qd) qd``."""
        return np.array(self._coriolis(q[1], q[2], qd[0], qd[1], qd[2]))

    def _coriolis(self, q2, q3, w1, w2, w3):
        s2, c2 = math.sin(q2), math.cos(q2)
        s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
        s3 = math.sin(q3)
        J23 = self.J23
        d2m11 = -2.0 * self.A2 * s2 * c2 - 2.0 * self.A3 * s23 * c23 - 2.0 * J23 * (s2 * c23 + c2 * s23)
        d3m11 = -2.0 * self.A3 * s23 * c23 - 2.0 * J23 * c2 * s23
        d3m22 = -2.0 * J23 * s3
        d3m23 = -J23 * s3
        h1 = (d2m11 * w2 + d3m11 * w3) * w1
        h2 = -0.5 * d2m11 * w1 * w1 + (d3m22 * w2 + d3m23 * w3) * w3
        h3 = -0.5 * d3m11 * w1 * w1 - 0.5 * d3m22 * w2 * w2
        return h1, h2, h3

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity torques ``g(q) = dU/dq`` (payload weight included)."""
        return np.array(self._gravity(q[1], q[2]))

    def _gravity(self, q2, q3):
        g3 = self.G3 * math.cos(q2 + q3)
        return 0.0, self.G2 * math.cos(q2) + g3, g3

    def friction_torque(self, qd: Sequence[float]) -> np.ndarray:
        """Viscous friction torques ``V qd``."""
        return np.array([f * w for f, w in zip(self.friction, qd)])

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``tau = M qdd + V qd + n(q, qd) + g(q)`` (eq. 1)."""
        return (self.mass_matrix(q) @ np.asarray(qdd, dtype=float) + self.friction_torque(qd)
                + self.coriolis(q, qd) + self.gravity(q))

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """Joint accelerations ``qdd = M^-1 (tau - V qd - n - g)`` (no saturation)."""
        return np.array(self._fd(q[0], q[1], q[2], qd[0], qd[1], qd[2], tau[0], tau[1], tau[2]))

    def _fd(self, q1, q2, q3, w1, w2, w3, t1, t2, t3):
        m11, m22, m23, m33 = self._mass(q2, q3)
        h1, h2, h3 = self._coriolis(q2, q3, w1, w2, w3)
        _, g2, g3 = self._gravity(q2, q3)
        f1, f2, f3 = self.friction
        b1 = t1 - f1 * w1 - h1
        b2 = t2 - f2 * w2 - h2 - g2
        b3 = t3 - f3 * w3 - h3 - g3
        det = m22 * m33 - m23 * m23
        return b1 / m11, (m33 * b2 - m23 * b3) / det, (m22 * b3 - m23 * b2) / det

    def energy(self, q, qd) -> float:
        """Total mechanical energy ``1/2 qd^T M qd + U(q)``, J."""
        qd = np.asarray(qd, dtype=float)
        return 0.5 * qd @ self.mass_matrix(q) @ qd + self.potential(q)

    def potential(self, q) -> float:
        """Potential energy of gravity (payload included), J, zero at the base."""
        return self.U0 + self.G2 * math.sin(q[1]) + self.G3 * math.sin(q[1] + q[2])

    def saturate(self, tau: Sequence[float]) -> tuple[float, float, float]:
        """Clip torques to the actuator limits ``+-tau_max``."""
        return tuple(min(max(float(t), -m), m) for t, m in zip(tau, self.tau_max))


def _check_pose(model: ArmModel, q1, q2, q3, tol):
    r = model.l2 * math.cos(q2) + model.l3 * math.cos(q2 + q3)
    s3 = math.sin(q3)
    if abs(r) < tol * (model.l2 + model.l3):
        raise SingularPoseError(
            f"singular pose q = ({q1:.6g}, {q2:.6g}, {q3:.6g}) rad: the tip is {r:.3e} m from the "
            f"waist axis (limit {tol * (model.l2 + model.l3):.3e} m), J is singular")
    if abs(s3) < tol:
        raise SingularPoseError(
            f"singular pose q = ({q1:.6g}, {q2:.6g}, {q3:.6g}) rad: elbow straight or folded, "
            f"|sin q3| = {abs(s3):.3e} < {tol:.3e}, J is singular")
    return r


def _jsolve(model: ArmModel, q1, q2, q3, w1, w2, w3, tol):
    """Solve ``J(q) x = w`` in closed form in the cylindrical frame of the waist."""
    r = _check_pose(model, q1, q2, q3, tol)
    c1, s1 = math.cos(q1), math.sin(q1)
    s2 = math.sin(q2)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    a = -model.l2 * s2 - model.l3 * s23
    b = -model.l3 * s23
    wr = c1 * w1 + s1 * w2
    wphi = -s1 * w1 + c1 * w2
    x1 = wphi / r
    # [[a, b], [r, l3 c23]] [x2, x3] = [wr, w3];  det = a l3 c23 - b r = l2 l3 sin q3
    det = model.l2 * model.l3 * math.sin(q3)
    d = model.l3 * c23
    return x1, (d * wr - b * w3) / det, (a * w3 - r * wr) / det
