r"""The paper's 3-joint arm: its parameters and its kinematics and rigid-body dynamics, in closed form.

Holds :class:`ArmParams` (the parameters, bounds declared on the fields), :data:`ARM_RULES` (the conditions
between them), :class:`ArmEquations` (the equations written once over an array namespace ``xp``, so that the
tracer turns them into C), :class:`ArmModel` (one arm, numpy vectors) and :class:`ArmBatch` (many arms at once),
the payload's coefficients, and :class:`ArmKernels` (how the compiled functions are traced from the equations).
The conventions, the Lagrangian and its checks: ``docs/model.md``; what an arm provides: ``docs/architecture.md``.

Imports: :mod:`fmu_common.bounds`, :mod:`fmu_common.codegen` (the tracer's types), :mod:`fmu_common.errors`,
:mod:`fmu_common.rules`, :mod:`fmu_common.xp`, numpy.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from operator import attrgetter

import numpy as np

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, bounded, check_fields
from fmu_common.codegen import TRACE, CArg, Trace
from fmu_common.errors import InvalidInputError, InvalidParameterError, SingularPoseError, UnreachablePoseError
from fmu_common.rules import Rule
from fmu_common.xp import MATH, NUMPY, ArrayNamespace

__all__ = [
    "ArmParams",
    "ARM_RULES",
    "ArmEquations",
    "ArmModel",
    "ArmBatch",
    "ArmKernels",
    "traced_model",
    "N_INERTIAL",
    "MODEL_PARAMS",
    "exceeds",
    "all_finite",
    "InvalidParameterError",
    "SingularPoseError",
    "UnreachablePoseError",
    "InvalidInputError",
    "check_inputs",
    "slender_rod_inertia",
    "COEFFICIENT_PARAMS",
    "coefficient_params",
    "model_coefficients",
    "payload_coefficients",
    "payload_moments",
]

LOAD_MODELS = ("mass", "weight")


def all_finite(values) -> bool:
    """Whether every float in ``values`` is finite (one sum; entry by entry only if it is not)."""
    s = sum(values)
    # x - x is 0 for a finite x and NaN for NaN or +-inf; a sum that overflowed is checked entry by entry
    return s - s == 0.0 or all(v - v == 0.0 for v in values)


def check_inputs(name: str, values) -> tuple[float, ...]:
    """Return ``values`` as floats, raising :class:`InvalidInputError` naming a non-finite entry."""
    out = tuple(map(float, values))
    if not all_finite(out):
        for i, v in enumerate(out):
            if v - v != 0.0:                  # NaN or +-inf
                raise InvalidInputError(f"input {name}[{i + 1}] = {v!r} is not finite")
    return out


def exceeds(tau, limits):
    r"""The saturation test, :math:`\exists i: |\tau_i| > \tau_{max,i}` (per case for arrays).

    The one place that decides whether a torque command saturates: the controllers'
    anti-windup and the batch's saturation time use it.
    """
    out = None
    for t, m in zip(tau, limits, strict=True):
        over = abs(t) > m
        out = over if out is None else out | over
    return out


def slender_rod_inertia(m: float, l: float) -> tuple[float, float, float]:
    """Principal inertias ``(Ia, Ip, In)`` of a uniform slender rod at its centre."""
    i = m * l * l / 12.0
    return (0.0, i, i)


def _off_link(xp, c, length):
    return (c < 0.0) | (c > length)


def _not_triangle(xp, a, p, n):
    """The principal moments of a physical rigid body satisfy the triangle inequality (to 1e-12 of their sum)."""
    tol = 1e-12 * xp.maximum(1.0, a + p + n)
    return (a + p < n - tol) | (p + n < a - tol) | (n + a < p - tol)


def _off_plane(xp, y):
    return y != 0.0


def _not_rigid(xp, ixx, iyy, izz, ixz):
    """A physical body's second moments at its centre of mass (integrals of x^2, y^2, z^2, x z) are positive
    semi-definite; this includes the triangle inequality of its moments."""
    sxx, syy, szz = (iyy + izz - ixx) / 2.0, (ixx + izz - iyy) / 2.0, (ixx + iyy - izz) / 2.0
    tol = 1e-12 * xp.maximum(1.0, ixx + iyy + izz)
    lowest = xp.minimum(xp.minimum(ixx, iyy), izz)
    lowest_second = xp.minimum(xp.minimum(sxx, syy), szz)
    return (lowest < 0.0) | (lowest_second < -tol) | (sxx * szz - ixz * ixz < -tol * tol)


# the conditions on ArmParams that no declared bound expresses (fmu_common.rules): checked here, traced into the
# C units' checks (fmu_plant.cmodel.arm_checks)
ARM_RULES = {
    "lc2": Rule(("lc2", "l2"), _off_link, "{p}lc2 must lie on the link, in [0, {p}l2 = {1}] m, got {0}"),
    "lc3": Rule(("lc3", "l3"), _off_link, "{p}lc3 must lie on the link, in [0, {p}l3 = {1}] m, got {0}"),
    "I2": Rule(("I2[1]", "I2[2]", "I2[3]"), _not_triangle,
               "{p}I2 = ({0}, {1}, {2}) violates the triangle inequality of principal inertias"),
    "I3": Rule(("I3[1]", "I3[2]", "I3[3]"), _not_triangle,
               "{p}I3 = ({0}, {1}, {2}) violates the triangle inequality of principal inertias"),
    "load_com": Rule(("load_com[2]",), _off_plane, "{p}load_com[2] = {0}: the payload's centre of mass must lie in "
                     "the arm's plane (y = 0; the model is symmetric about it)"),
    "load_inertia": Rule(("load_inertia[1]", "load_inertia[2]", "load_inertia[3]", "load_inertia_xz"), _not_rigid,
                         "{p}load_inertia = ({0}, {1}, {2}) with {p}load_inertia_xz = {3} is not the inertia of a "
                         "rigid body (its second moments must be positive semi-definite)"),
}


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
    load_com : tuple of 3 floats
        The payload's centre of mass in the frame of link 3 at the tip, m: x along the link
        (outwards), y along the joint axes, z in the arm's plane normal to the link (up when the
        link points horizontally away from the waist). ``y`` must be 0: the model keeps the arm
        symmetric about its vertical plane (``M12 = M13 = 0``).
    load_inertia : tuple of 3 floats
        The payload's moments of inertia at its centre of mass about the x, y, z axes of that
        frame, kg m^2 (``mass`` mode only; with ``load_inertia_xz`` a physical inertia tensor).
    load_inertia_xz : float
        Its product of inertia ``Ixz = -integral(x z dm)`` (the tensor's entry, as in URDF), kg m^2;
        the products with y are 0 (symmetry about the arm's plane).
    """

    I1: float = bounded(3.0, bounds=POSITIVE)
    h0: float = bounded(0.8, bounds=NON_NEGATIVE, why="(the shoulder is above the base)")
    m2: float = bounded(25.0, bounds=POSITIVE)
    m3: float = bounded(20.0, bounds=POSITIVE)
    l2: float = bounded(0.8, bounds=POSITIVE)
    l3: float = bounded(0.8, bounds=POSITIVE)
    lc2: float | None = bounded(None, optional=True)             # on the link: ARM_RULES["lc2"]
    lc3: float | None = bounded(None, optional=True)
    I2: tuple[float, float, float] | None = bounded(None, bounds=NON_NEGATIVE, size=3, optional=True)
    I3: tuple[float, float, float] | None = bounded(None, bounds=NON_NEGATIVE, size=3, optional=True)
    friction: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), bounds=NON_NEGATIVE, size=3)
    g: float = bounded(9.81, bounds=NON_NEGATIVE)
    m_load: float = bounded(0.0, bounds=NON_NEGATIVE)
    load_model: str = "mass"
    tau_max: tuple[float, float, float] = bounded((500.0, 500.0, 500.0), bounds=POSITIVE, size=3)
    load_com: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), size=3)
    load_inertia: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), bounds=NON_NEGATIVE, size=3)
    load_inertia_xz: float = bounded(0.0)

    def __post_init__(self) -> None:
        s = object.__setattr__
        check_fields(self)                       # the declared bounds (also the FMU's, fmu_plant.parameters)
        if self.load_model not in LOAD_MODELS:
            raise InvalidParameterError(
                f"load_model must be one of {LOAD_MODELS}, got {self.load_model!r}")
        for name, link in (("lc2", "l2"), ("lc3", "l3")):
            v = getattr(self, name)
            length = getattr(self, link)
            v = length / 2.0 if v is None else v
            ARM_RULES[name].check(v, length)
            s(self, name, v)
        for name, m, l in (("I2", self.m2, self.l2), ("I3", self.m3, self.l3)):
            v = getattr(self, name)
            if v is None:
                v = slender_rod_inertia(m, l)
            ARM_RULES[name].check(*v)
            s(self, name, v)
        ARM_RULES["load_com"].check(self.load_com[1])
        ARM_RULES["load_inertia"].check(*self.load_inertia, self.load_inertia_xz)

    def with_updates(self, **changes) -> ArmParams:
        """A copy with some fields changed (validated again)."""
        return checked_replace(self, "arm", changes)

    # what every arm's description provides (docs/architecture.md, "What an arm provides")
    arm = None               # the name of a described arm (fmu_plant/arms/<arm>.toml); None: the paper's

    @property
    def n(self) -> int:
        """The number of joints."""
        return ArmEquations.n

    @property
    def task(self) -> tuple:
        """The tip's task coordinates (the base frame's axes x, y, z)."""
        return ArmEquations.task

    @property
    def m(self) -> int:
        """The number of task coordinates."""
        return ArmEquations.m

    def model(self) -> ArmModel:
        """The model of this arm (:class:`ArmModel`)."""
        return ArmModel(self)

    @staticmethod
    def batch_model(cases) -> ArmBatch:
        """The model of the arms ``cases`` (each an :class:`ArmParams`) at once (:class:`ArmBatch`)."""
        return ArmBatch(cases)


def checked_replace(obj, what: str, changes: dict):
    """``dataclasses.replace`` that names an unknown field (``what``: "arm", "controller", ...)."""
    names = {f.name for f in fields(obj)}
    for k in changes:
        if k not in names:
            raise InvalidParameterError(f"unknown {what} parameter {k!r}; known: {sorted(names)}")
    return replace(obj, **changes)


def payload_moments(p: ArmParams, xp: ArrayNamespace = MATH, mass=None) -> tuple:
    r"""The payload's inertial parameters about the tip, in the frame of ``load_com``:
    ``(m_L, s_x, s_z, T_xx, T_yy, T_zz, T_xz)`` for its inertia (zero in ``weight`` mode) and
    ``(m_W, s_{W,x}, s_{W,z})`` for its weight: mass, first moments :math:`m c`, and the second
    moments :math:`T = \int r r^T dm` about the tip (from the inertia at the centre of mass by the
    parallel-axis theorem). The arm's coefficients are linear in these (:func:`payload_coefficients`).

    ``p``: checked :class:`ArmParams`, or a mapping of :data:`COEFFICIENT_PARAMS` with ``mass`` (whether
    the payload model is ``mass``) given; branch-free against ``xp`` (traced into C)."""
    if isinstance(p, ArmParams):
        mass = p.load_model == "mass"
        p = coefficient_params(p)
    mW = p["m_load"]
    mL = xp.where(mass, mW, 0.0)
    cx, cz = p["load_com1"], p["load_com3"]
    ixx = xp.where(mass, p["load_inertia1"], 0.0)
    iyy = xp.where(mass, p["load_inertia2"], 0.0)
    izz = xp.where(mass, p["load_inertia3"], 0.0)
    ixz = xp.where(mass, p["load_inertia_xz"], 0.0)
    sx, sz = mL * cx, mL * cz
    inertial = (mL, sx, sz, (iyy + izz - ixx) / 2.0 + sx * cx, (ixx + izz - iyy) / 2.0,
                (ixx + iyy - izz) / 2.0 + sz * cz, sz * cx - ixz)
    return inertial, (mW, mW * cx, mW * cz)


def payload_coefficients(inertial, weight, l2, l3, g) -> tuple:
    r"""What a rigid payload at the tip adds to the arm's coefficients, linear in its parameters.

    ``inertial = (m_L, s_x, s_z, T_xx, T_yy, T_zz, T_xz)`` and ``weight = (m_W, s_{W,x}, s_{W,z})``
    as :func:`payload_moments` gives them (any values: the map is linear, so the regressor of one
    parameter is the model of its unit). With the second moments about the elbow
    :math:`S_{aa} = T_{xx} + 2 l_3 s_x + m_L l_3^2`, :math:`S_{pp} = T_{zz}`,
    :math:`S_{nn} = T_{yy}`, :math:`S_{ap} = T_{xz} + l_3 s_z`, returns the additions
    ``(A0, A2, A3, J22, J33, J23, G2, G3, J23s, P3, G3s)``:
    :math:`(S_{nn} + S_{pp},\ m_L l_2^2,\ S_{aa} - S_{pp},\ m_L l_2^2,\ S_{aa} + S_{pp},\
    l_2 (m_L l_3 + s_x),\ m_W l_2 g,\ (m_W l_3 + s_{W,x}) g,\ l_2 s_z,\ S_{ap},\ s_{W,z} g)`.
    """
    mL, sx, sz, txx, tyy, tzz, txz = inertial
    mW, wx, wz = weight
    saa = mL * l3 ** 2 + (2.0 * l3 * sx + txx)
    spp = tzz
    m2l = mL * l2 ** 2
    return (tyy + spp, m2l, saa - spp, m2l, saa + spp, (mL * l3 + sx) * l2, mW * l2 * g, (mW * l3 + wx) * g,
            l2 * sz, txz + l3 * sz, wz * g)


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


class ArmEquations:
    r"""The arm's equations, written once for one case or a batch of cases.

    A subclass provides the constant coefficients (:data:`COEFFICIENTS`,
    ``friction`` and ``tau_max`` as 3-tuples) as floats (:class:`ArmModel`) or as
    arrays with one entry per case (:class:`ArmBatch`), and the array namespace
    ``xp`` they are evaluated with. Every method is a pure function of its
    arguments and the coefficients; joint variables come as scalars (or arrays)
    ``q1, q2, q3`` (rad), ``w1, w2, w3`` (``qd``, rad/s), never as vectors.

    The trigonometry of a pose is evaluated once, by :meth:`shape`, and passed to
    the kinematics, the singularity test, the Jacobian solve and the dynamics as the
    tuple ``S = (C1, S1, C2, S2, C23, S23, C3, S3, r)`` with ``r = l2 C2 + l3 C23``
    the tip's distance from the waist axis. The forward dynamics, which needs nothing
    else, lets :meth:`dynamics_terms` evaluate it (one call fewer per RK4 stage).
    """

    COEFFICIENTS = ("A0", "A2", "A3", "J22", "J33", "J23", "G2", "G3", "U0", "l2", "l3", "h0", "J23s", "P3", "G3s")
    xp: ArrayNamespace = MATH
    n = 3                    # joints: waist, shoulder, elbow
    task = ("x", "y", "z")   # the tip's task coordinates (the base frame's axes)
    m = len(task)
    SINGULAR_WHEN = "r or |sin q3| below singular_tol"      # what task_singular tests, in words

    def _pack(self) -> None:
        """The coefficients as tuples for the hot paths (one attribute load, then unpacking),
        with the constant factors of the equations evaluated once: the same floating-point
        operations as written out in full, so the results are the same to the bit."""
        self.inertial = (self.A0, self.A2, self.A3, self.J33, self.J23, self.G2, self.G3,
                         self.J22 + self.J33, 2.0 * self.A3, 2.0 * self.J23, -2.0 * self.A2,
                         # a payload's centre of mass off the link's axis (0 without)
                         self.J23s, self.G3s, 2.0 * self.J23s, 2.0 * self.P3)
        self.geometry = (self.l2, self.l3, self.h0)
        self.trig = (self.xp.sin, self.xp.cos)

    # ------------------------------------------------------------------ kinematics
    def shape(self, q1, q2, q3) -> tuple:
        """The pose's sines and cosines and its reach: ``(C1, S1, C2, S2, C23, S23, C3, S3, r)``."""
        sin, cos = self.trig
        l2, l3, _ = self.geometry
        c1, s1 = cos(q1), sin(q1)
        c2, s2 = cos(q2), sin(q2)
        q23 = q2 + q3
        c23, s23 = cos(q23), sin(q23)
        return c1, s1, c2, s2, c23, s23, cos(q3), sin(q3), l2 * c2 + l3 * c23

    def kinematics(self, S, w1=None, w2=None, w3=None) -> tuple:
        r"""Tip position, velocity and velocity product ``(p, J qd, Jdot qd)`` as 9 values
        (the position alone, 3 values, without joint velocities).

        In the waist's cylindrical frame, with :math:`\omega_{23} = \dot q_2 + \dot q_3`,

        .. math::

            r &= l_2 C_2 + l_3 C_{23}, \quad z = h_0 + l_2 S_2 + l_3 S_{23}, \quad
            p = (r C_1, r S_1, z) \\
            \dot r &= -l_2 S_2 \dot q_2 - l_3 S_{23} \omega_{23}, \quad
            \dot z = r \dot q_2 + l_3 C_{23} \dot q_3, \quad
            \dot p = (\dot r C_1 - r \dot q_1 S_1,\ \dot r S_1 + r \dot q_1 C_1,\ \dot z) \\
            \ddot r_0 &= -l_2 C_2 \dot q_2^2 - l_3 C_{23} \omega_{23}^2 - r \dot q_1^2, \quad
            \ddot z_0 = -l_2 S_2 \dot q_2^2 - l_3 S_{23} \omega_{23}^2 \\
            \dot J \dot q &= (\ddot r_0 C_1 - 2 \dot r \dot q_1 S_1,\
            \ddot r_0 S_1 + 2 \dot r \dot q_1 C_1,\ \ddot z_0)
        """
        c1, s1, c2, s2, c23, s23, _, _, r = S
        l2, l3, h0 = self.geometry
        l2s2, l3s23 = l2 * s2, l3 * s23
        if w1 is None:
            return r * c1, r * s1, h0 + l2s2 + l3s23
        w23 = w2 + w3
        l3c23 = l3 * c23
        a2 = -l2s2 * w2                         # -l2 S2 qd2  ((-l2) S2 = -(l2 S2) exactly)
        b3 = l3s23 * w23                        # l3 S23 w23
        rd = a2 - b3
        rw = r * w1
        rdd = -l2 * c2 * w2 * w2 - l3c23 * w23 * w23 - rw * w1
        ephi = 2.0 * rd * w1
        return (r * c1, r * s1, h0 + l2s2 + l3s23,
                rd * c1 - rw * s1, rd * s1 + rw * c1, r * w2 + l3c23 * w3,
                rdd * c1 - ephi * s1, rdd * s1 + ephi * c1, a2 * w2 - b3 * w23)

    def tip(self, q1, q2, q3, w1, w2, w3) -> tuple:
        """Tip position and velocity ``((x, y, z), (vx, vy, vz))``."""
        k = self.kinematics(self.shape(q1, q2, q3), w1, w2, w3)
        return k[:3], k[3:6]

    def is_singular(self, S, tol):
        """Whether ``J`` is within ``tol`` of singular: ``|r| < tol (l2 + l3)`` or ``|S3| < tol``."""
        return (abs(S[8]) < tol * (self.l2 + self.l3)) | (abs(S[7]) < tol)

    def check_pose(self, q1, q2, q3, S, tol):  # pragma: no cover - subclasses decide
        """Raise (one case) or flag (a batch) a pose where ``J`` is singular."""
        raise NotImplementedError

    def ik(self, x, y, z, down) -> tuple:
        """The closed-form inverse kinematics of :meth:`ArmModel.inverse_kinematics`, against ``xp``:
        ``(q1, q2, q3, on_axis, unreachable, r, d2)`` for the tip at ``(x, y, z)`` on the elbow branch
        ``down`` (else up), with the flags of the two failures (``r < 1e-12``: on the waist axis; the
        distance outside the reach), ``r`` the distance from the waist axis and ``d2`` the squared
        distance from the shoulder. An unreachable point gives zero angles."""
        xp = self.xp
        l2, l3, h0 = self.geometry
        r = xp.hypot(x, y)
        zz = z - h0
        d2 = r * r + zz * zz
        c3 = (d2 - l2 ** 2 - l3 ** 2) / (2.0 * l2 * l3)
        unreachable = (c3 < -1.0) | (c3 > 1.0) | (c3 != c3)        # not -1 <= c3 <= 1 (NaN too)

        def solve():
            q3 = xp.acos(c3) * xp.where(down, 1.0, -1.0)
            q2 = xp.atan2(zz, r) - xp.atan2(l3 * xp.sin(q3), l2 + l3 * xp.cos(q3))
            return xp.atan2(y, x), q2, q3

        q1, q2, q3 = xp.select((unreachable,), (lambda: (0.0, 0.0, 0.0),), solve)
        return q1, q2, q3, r < 1e-12, unreachable, r, d2

    def jacobian_solve(self, S, x1, x2, x3) -> tuple:
        r"""Solve ``J(q) a = x`` in closed form (the pose must be regular: :meth:`check_pose`).

        In the waist's frame, :math:`x_r = C_1 x_1 + S_1 x_2`,
        :math:`x_\phi = -S_1 x_1 + C_1 x_2`; then :math:`a_1 = x_\phi / r` and
        :math:`[[\alpha, \beta], [r, l_3 C_{23}]] (a_2, a_3) = (x_r, x_3)` with
        :math:`\alpha = -l_2 S_2 - l_3 S_{23}`, :math:`\beta = -l_3 S_{23}` and
        determinant :math:`l_2 l_3 S_3`.
        """
        c1, s1, _, s2, c23, s23, _, s3, r = S
        l2, l3, _ = self.geometry
        b = -l3 * s23
        a = -l2 * s2 + b
        xr = c1 * x1 + s1 * x2
        xphi = -s1 * x1 + c1 * x2
        det = l2 * l3 * s3
        d = l3 * c23
        return xphi / r, (d * xr - b * x3) / det, (a * x3 - r * xr) / det

    # ------------------------------------------------------------------ dynamics
    def dynamics_terms(self, q2, q3, w1, w2, w3, S=None) -> tuple:
        r"""``(M11, M22, M23, M33, n1, n2, n3, g2, g3)`` at joint angles ``q2, q3`` and velocities ``w``.

        The terms the forward and the inverse dynamics share. ``S``: the pose's
        :meth:`shape` if the caller has it; otherwise the sines and cosines are
        evaluated here.

        ``M`` as in the module docstring (``M12 = M13 = 0``, ``g1 = 0``); its only
        non-zero partial derivatives

        .. math::

            \partial_2 M_{11} &= -2 A_2 S_2 C_2 - 2 A_3 S_{23} C_{23} - 2 J_{23} (S_2 C_{23} + C_2 S_{23}), \quad
            \partial_3 M_{11} = -2 A_3 S_{23} C_{23} - 2 J_{23} C_2 S_{23} \\
            \partial_3 M_{22} &= -2 J_{23} S_3, \quad \partial_3 M_{23} = -J_{23} S_3

        give the Coriolis/centrifugal torques (Christoffel symbols of ``M``)

        .. math::

            n_1 = (\partial_2 M_{11} \dot q_2 + \partial_3 M_{11} \dot q_3) \dot q_1, \quad
            n_2 = -\tfrac12 \partial_2 M_{11} \dot q_1^2
                  + (\partial_3 M_{22} \dot q_2 + \partial_3 M_{23} \dot q_3) \dot q_3, \quad
            n_3 = -\tfrac12 \partial_3 M_{11} \dot q_1^2 - \tfrac12 \partial_3 M_{22} \dot q_2^2

        and gravity is :math:`g_3 = G_3 C_{23}`, :math:`g_2 = G_2 C_2 + g_3`.
        """
        if S is None:
            sin, cos = self.trig
            c2, s2 = cos(q2), sin(q2)
            q23 = q2 + q3
            c23, s23 = cos(q23), sin(q23)
            c3, s3 = cos(q3), sin(q3)
        else:
            _, _, c2, s2, c23, s23, c3, s3, _ = S
        A0, A2, A3, J33, J23, G2, G3, J22_J33, A3x2, J23x2, A2xm2, J23s, G3s, J23sx2, P3x2 = self.inertial
        u = J23x2 * c2                          # 2 J23 C2
        t = A3x2 * s23 * c23                    # 2 A3 S23 C23
        # a centre of mass off link 3's axis (J23s, P3, G3s; all 0 for a payload on it): M11 gains
        # -2 J23s C2 S23 - 2 P3 S23 C23, M22 and M23 gain -2 J23s S3 and -J23s S3, g3 gains -G3s S23
        us = J23sx2 * c2                        # 2 J23s C2
        cc = P3x2 * (c23 * c23 - s23 * s23)     # 2 P3 (C23^2 - S23^2)
        m11 = A0 + A2 * c2 * c2 + A3 * c23 * c23 + u * c23 - (us * s23 + P3x2 * s23 * c23)
        m22 = J22_J33 + J23x2 * c3 - J23sx2 * s3
        m23 = J33 + J23 * c3 - J23s * s3
        d2m11 = A2xm2 * s2 * c2 - t - J23x2 * (s2 * c23 + c2 * s23) + (J23sx2 * (s2 * s23 - c2 * c23) - cc)
        d3m11 = -t - u * s23 - (us * c23 + cc)
        d3m22 = -J23x2 * s3 - J23sx2 * c3
        d3m23 = -J23 * s3 - J23s * c3
        h1 = (d2m11 * w2 + d3m11 * w3) * w1
        h2 = -0.5 * d2m11 * w1 * w1 + (d3m22 * w2 + d3m23 * w3) * w3
        h3 = -0.5 * d3m11 * w1 * w1 - 0.5 * d3m22 * w2 * w2
        g3 = G3 * c23 - G3s * s23
        return m11, m22, m23, J33, h1, h2, h3, G2 * c2 + g3, g3

    def joint_acceleration(self, q1, q2, q3, w1, w2, w3, t1, t2, t3, S=None) -> tuple:
        r"""Forward dynamics ``qdd = M^-1 (tau - V qd - n - g)`` (no saturation).

        The protocol :func:`fmu_plant.integration.rk4_step` integrates; ``M`` is solved
        in closed form (block diagonal: ``M11`` and a 2x2 block). ``S``: the pose's
        :meth:`shape`, if the caller has it.
        """
        m11, m22, m23, m33, h1, h2, h3, g2, g3 = self.dynamics_terms(q2, q3, w1, w2, w3, S)
        f1, f2, f3 = self.friction
        b1 = t1 - f1 * w1 - h1
        b2 = t2 - f2 * w2 - h2 - g2
        b3 = t3 - f3 * w3 - h3 - g3
        det = m22 * m33 - m23 * m23
        return b1 / m11, (m33 * b2 - m23 * b3) / det, (m22 * b3 - m23 * b2) / det

    @property
    def tip_args(self) -> tuple:
        """The coefficient arguments of the compiled tip (:func:`fmu_plant.kernel.tip_function`): ``(geometry,)``."""
        return (self.geometry,)

    # (a C getter: the plant core reads it every step)
    step_args = property(attrgetter("inertial", "friction"), doc="The coefficient arguments of the compiled RK4 "
                         "step (:func:`fmu_plant.kernel.rk4_function`): ``(inertial, friction)``.")

    @property
    def law_args(self) -> tuple:
        """The coefficient arguments of the compiled control law (:func:`fmu_controller.law_kernel.law_source`):
        ``(geometry, inertial, friction)``."""
        return self.geometry, self.inertial, self.friction

    def capture_velocities(self, empty, q, qd) -> tuple:
        r"""The velocities :math:`M^{-1} M_{empty} \dot q` of this arm (the payload attached) after a perfectly
        inelastic capture at the pose ``q`` from the velocities ``qd`` of ``empty``, the arm without it
        (:func:`fmu_plant.integration.capture`): ``M`` in closed form (``M11`` and a 2x2 block)."""
        q2, q3 = q[1], q[2]
        w1, w2, w3 = qd
        e11, e22, e23, e33 = empty.dynamics_terms(q2, q3, 0.0, 0.0, 0.0)[:4]
        l11, l22, l23, l33 = self.dynamics_terms(q2, q3, 0.0, 0.0, 0.0)[:4]
        p1, p2, p3 = e11 * w1, e22 * w2 + e23 * w3, e23 * w2 + e33 * w3     # momentum before, M_empty qd
        det = l22 * l33 - l23 * l23
        return p1 / l11, (l33 * p2 - l23 * p3) / det, (l22 * p3 - l23 * p2) / det

    def joint_torque(self, q2, q3, w1, w2, w3, a1, a2, a3, S=None) -> tuple:
        """Inverse dynamics ``tau = M qdd + n + g + V qd`` (eq. 1) at joint angles ``q2, q3`` (``q1`` is cyclic)."""
        m11, m22, m23, m33, h1, h2, h3, g2, g3 = self.dynamics_terms(q2, q3, w1, w2, w3, S)
        f1, f2, f3 = self.friction
        return (m11 * a1 + h1 + f1 * w1,
                m22 * a2 + m23 * a3 + h2 + g2 + f2 * w2,
                m23 * a2 + m33 * a3 + h3 + g3 + f3 * w3)

    # ------------------------------------------------------------------ the task-space law's model (n, m: above)

    def pose(self, q) -> tuple:
        """The pose ``P`` the other methods of the law's model take: :meth:`shape` of ``q`` (3 angles)."""
        q1, q2, q3 = q
        return self.shape(q1, q2, q3)

    def task_kinematics(self, P, qd) -> tuple:
        r"""``(p, v, a0)``: the tip :math:`p(q)`, :math:`v = J(q)\dot q` and :math:`\dot J \dot q`, 3 values
        each (:meth:`kinematics`)."""
        k = self.kinematics(P, *qd)
        return k[0:3], k[3:6], k[6:9]

    def task_position(self, P) -> tuple:
        """The tip :math:`p(q) = (x, y, z)` at the pose ``P`` (:meth:`pose`; :meth:`kinematics` without
        velocities), m."""
        return self.kinematics(P)

    def task_singular(self, P, tol):
        """Whether ``J`` is within ``tol`` of singular at the pose ``P`` (:meth:`is_singular`)."""
        return self.is_singular(P, tol)

    def check_task_pose(self, q, P, tol):
        """Raise (one case) or flag (a batch) a pose where ``J`` is singular (:meth:`check_pose`)."""
        return self.check_pose(*q, P, tol)

    def task_solve(self, P, x) -> tuple:
        r""":math:`J(q)^{-1} x` at a regular pose (:meth:`jacobian_solve`)."""
        return self.jacobian_solve(P, *x)

    def task_torque(self, q, qd, P, a) -> tuple:
        r"""The inverse dynamics :math:`M(q) a + n(q, \dot q) + g(q) + V \dot q` (:meth:`joint_torque`)."""
        return self.joint_torque(q[1], q[2], *qd, *a, P)

    def task_gravity(self, q, P) -> tuple:
        """The gravity torques ``g(q)`` at the pose ``P`` (:meth:`dynamics_terms`; ``g1 = 0``)."""
        return (0.0, *self.dynamics_terms(q[1], q[2], 0.0, 0.0, 0.0, P)[7:9])

    def saturate(self, tau) -> tuple:
        """Clip torques to the actuator limits ``+-tau_max``."""
        t1, t2, t3 = tau
        m1, m2, m3 = self.tau_max
        clip = self.xp.clip
        return clip(t1, -m1, m1), clip(t2, -m2, m2), clip(t3, -m3, m3)


# the parameters model_coefficients reads, in the order of a generated function's array
COEFFICIENT_PARAMS = ("I1", "h0", "m2", "m3", "l2", "l3", "lc2", "lc3", "Ia2", "Ip2", "In2", "Ia3", "Ip3", "In3",
                      "friction1", "friction2", "friction3", "g", "m_load", "load_com1", "load_com3",
                      "load_inertia1", "load_inertia2", "load_inertia3", "load_inertia_xz")


def coefficient_params(p: ArmParams) -> dict:
    """The values of :data:`COEFFICIENT_PARAMS` of the checked parameters ``p`` (inertias per axis)."""
    (Ia2, Ip2, In2), (Ia3, Ip3, In3), (f1, f2, f3) = p.I2, p.I3, p.friction
    (cx, _, cz), (ixx, iyy, izz) = p.load_com, p.load_inertia
    return {"I1": p.I1, "h0": p.h0, "m2": p.m2, "m3": p.m3, "l2": p.l2, "l3": p.l3, "lc2": p.lc2, "lc3": p.lc3,
            "Ia2": Ia2, "Ip2": Ip2, "In2": In2, "Ia3": Ia3, "Ip3": Ip3, "In3": In3,
            "friction1": f1, "friction2": f2, "friction3": f3, "g": p.g, "m_load": p.m_load,
            "load_com1": cx, "load_com3": cz, "load_inertia1": ixx, "load_inertia2": iyy, "load_inertia3": izz,
            "load_inertia_xz": p.load_inertia_xz}


def model_coefficients(xp: ArrayNamespace, p, mass) -> dict:
    """The coefficients of :data:`ArmEquations.COEFFICIENTS` (and ``friction``) of the parameters ``p`` (a
    mapping of :data:`COEFFICIENT_PARAMS`); ``mass``: whether the payload is a point mass (else its weight
    only). Written once for :class:`ArmModel` and the generated code (``xp``)."""
    mL = xp.where(mass, p["m_load"], 0.0)               # inertial mass of the payload
    mW = p["m_load"]                                    # gravitational mass of the payload
    Ia2, Ip2, In2 = p["Ia2"], p["Ip2"], p["In2"]
    Ia3, Ip3, In3 = p["Ia3"], p["Ip3"], p["In3"]
    m2, m3, l2, l3, lc2, lc3, g, h0 = (p[k] for k in ("m2", "m3", "l2", "l3", "lc2", "lc3", "g", "h0"))
    cx = p["load_com1"]
    m3b = m3 + mL
    # the payload's share (payload_coefficients), written into the link terms in the order that keeps a
    # point mass at the tip the same floating-point operations as m_L l3^2, m_L l3 l2, m_W l3 g
    dA0, _, dA3, _, dJ33, _, _, _, J23s, P3, G3s = payload_coefficients(*payload_moments(p, xp, mass), l2, l3, g)
    return {
        "A0": p["I1"] + Ia2 + Ia3 + dA0,
        "A2": m2 * lc2 ** 2 + Ip2 - Ia2 + m3b * l2 ** 2,
        "A3": m3 * lc3 ** 2 + Ip3 - Ia3 + dA3,
        "J22": m2 * lc2 ** 2 + In2 + m3b * l2 ** 2,
        "J33": m3 * lc3 ** 2 + In3 + dJ33,
        "J23": (m3 * lc3 + (mL * l3 + mL * cx)) * l2,
        "G2": (m2 * lc2 + (m3 + mW) * l2) * g,
        "G3": (m3 * lc3 + (mW * l3 + mW * cx)) * g,
        "J23s": J23s, "P3": P3, "G3s": G3s,
        "U0": (m2 + m3 + mW) * g * h0,                  # constant part of the potential (the shoulder's height)
        "l2": l2, "l3": l3, "h0": h0,
        "friction": (p["friction1"], p["friction2"], p["friction3"]),
    }


class ArmModel(ArmEquations):
    """The arm's kinematics and dynamics for one parameter set (constant, floats).

    The hot paths (plant, controllers, simulations) call the scalar methods of
    :class:`ArmEquations`; the methods here take and return vectors (numpy) for
    analysis and tests and are built on them.

    :attr:`kernels` says how the compiled functions of these equations are traced (:class:`ArmKernels`); a
    subclass has other equations, so it has none (None: the Python path) unless it sets its own.
    """

    kernels = None            # ArmKernels(ArmModel), set below

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "kernels" not in cls.__dict__:
            cls.kernels = None

    def __init__(self, params: ArmParams | None = None) -> None:
        self.params = p = params if params is not None else ArmParams()
        self.__dict__.update(model_coefficients(MATH, coefficient_params(p), p.load_model == "mass"))
        self.tau_max = p.tau_max
        self._pack()

    def without_payload(self) -> ArmModel:
        """The same arm carrying nothing (``m_load = 0``): the plant's arm while the gripper is open."""
        return ArmModel(replace(self.params, m_load=0.0))

    def __repr__(self) -> str:
        return f"ArmModel({self.params!r})"

    def check_pose(self, q1, q2, q3, S, tol) -> bool:
        """Raise :class:`SingularPoseError` naming the pose if ``J`` is within ``tol`` of singular.

        The two singularities are the tip on the waist axis (``r = 0``) and a
        straight or folded elbow (``sin q3 = 0``); ``tol`` bounds ``r / (l2 + l3)``
        and ``|sin q3|``. Returns False (the pose is regular), as the per-case flag
        of :class:`ArmBatch`.
        """
        if self.is_singular(S, tol):
            r, s3, reach = S[8], S[7], tol * (self.l2 + self.l3)
            pose = f"singular pose q = ({q1:.6g}, {q2:.6g}, {q3:.6g}) rad"
            if abs(r) < reach:
                raise SingularPoseError(f"{pose}: the tip is {r:.3e} m from the waist axis "
                                        f"(limit {reach:.3e} m), J is singular")
            raise SingularPoseError(f"{pose}: elbow straight or folded, |sin q3| = {abs(s3):.3e} < {tol:.3e}, "
                                    f"J is singular")
        return False

    # ------------------------------------------------------------------ paper form
    def paper_coefficients(self) -> PaperCoefficients:
        """The paper's ``J11 .. M3`` for these parameters (exact for slender links)."""
        return PaperCoefficients(J11=self.A0, J22=self.J22, J33=self.J33, J23=self.J23,
                                 M2=self.G2, M3=self.G3, A0=self.A0, A2=self.A2, A3=self.A3)

    # ------------------------------------------------------------------ kinematics (vectors)
    def _shape(self, q):
        return self.shape(q[0], q[1], q[2])

    def tip_position(self, q: Sequence[float]) -> np.ndarray:
        """Tip position ``p(q)`` in base coordinates (x, y, z), m."""
        return np.array(self.kinematics(self._shape(q)))

    def tip_velocity(self, q, qd) -> np.ndarray:
        """Tip velocity ``J(q) qd``, m/s."""
        return np.array(self.kinematics(self._shape(q), qd[0], qd[1], qd[2])[3:6])

    def jdot_qd(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """The velocity product ``Jdot(q, qd) qd`` (the tip's acceleration at zero qdd)."""
        return np.array(self.kinematics(self._shape(q), qd[0], qd[1], qd[2])[6:9])

    def jacobian(self, q: Sequence[float]) -> np.ndarray:
        """Tip Jacobian ``J = dp/dq`` (3x3)."""
        c1, s1, _, s2, c23, s23, _, _, r = self._shape(q)
        a = -self.l2 * s2 - self.l3 * s23       # dr/dq2
        b = -self.l3 * s23                       # dr/dq3
        return np.array([[-r * s1, a * c1, b * c1],
                         [r * c1, a * s1, b * s1],
                         [0.0, r, self.l3 * c23]])

    def jacobian_det(self, q: Sequence[float]) -> float:
        """``det J = -r l2 l3 sin q3`` with ``r`` the tip's distance from the waist axis."""
        S = self._shape(q)
        return -S[8] * self.l2 * self.l3 * S[7]

    def solve_jacobian(self, q: Sequence[float], w: Sequence[float], tol: float = 1e-3) -> np.ndarray:
        """Solve ``J(q) x = w`` in closed form (raises near a singular pose)."""
        S = self._shape(q)
        self.check_pose(q[0], q[1], q[2], S, tol)
        return np.array(self.jacobian_solve(S, w[0], w[1], w[2]))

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
        q1, q2, q3, on_axis, unreachable, r, d2 = self.ik(x, y, z, elbow == "down")
        if on_axis:
            raise SingularPoseError(f"p = {tuple(p)} lies on the waist axis: q1 is undefined")
        if unreachable:
            raise UnreachablePoseError(
                f"p = {tuple(p)} is at distance {math.sqrt(d2):.6g} m from the shoulder; "
                f"the arm reaches [{abs(self.l2 - self.l3):.6g}, {self.l2 + self.l3:.6g}] m")
        return np.array([q1, q2, q3])

    # ------------------------------------------------------------------ dynamics (vectors)
    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` (3x3, symmetric positive definite)."""
        m11, m22, m23, m33 = self.dynamics_terms(q[1], q[2], 0.0, 0.0, 0.0)[:4]
        return np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])

    def mass_matrix_derivatives(self, q: Sequence[float]) -> np.ndarray:
        r"""``dM[i, j, k] = dM_ij / dq_k`` (3x3x3), read off the Coriolis torques of :meth:`dynamics_terms`.

        With unit joint velocities :math:`e_k`, :math:`n(e_1) = (0, -\tfrac12 \partial_2 M_{11},
        -\tfrac12 \partial_3 M_{11})`, :math:`n_3(e_2) = -\tfrac12 \partial_3 M_{22}` and
        :math:`n_2(e_3) = \partial_3 M_{23}` (exact in floating point: the factors are powers of two).
        """
        q2, q3 = q[1], q[2]
        n_1 = self.dynamics_terms(q2, q3, 1.0, 0.0, 0.0)[4:7]
        n_2 = self.dynamics_terms(q2, q3, 0.0, 1.0, 0.0)[4:7]
        n_3 = self.dynamics_terms(q2, q3, 0.0, 0.0, 1.0)[4:7]
        d = np.zeros((3, 3, 3))
        d[0, 0, 1], d[0, 0, 2] = -2.0 * n_1[1], -2.0 * n_1[2]
        d[1, 1, 2] = -2.0 * n_2[2]
        d[1, 2, 2] = d[2, 1, 2] = n_3[1]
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
        return np.array(self.dynamics_terms(q[1], q[2], qd[0], qd[1], qd[2])[4:7])

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity torques ``g(q) = dU/dq`` (payload weight included)."""
        return np.array((0.0, *self.dynamics_terms(q[1], q[2], 0.0, 0.0, 0.0)[7:9]))

    def friction_torque(self, qd: Sequence[float]) -> np.ndarray:
        """Viscous friction torques ``V qd``."""
        return np.array([f * w for f, w in zip(self.friction, qd)])

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``tau = M qdd + V qd + n(q, qd) + g(q)`` (eq. 1)."""
        return np.array(self.joint_torque(q[1], q[2], qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2]))

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """Joint accelerations ``qdd = M^-1 (tau - V qd - n - g)`` (no saturation)."""
        return np.array(self.joint_acceleration(q[0], q[1], q[2], qd[0], qd[1], qd[2], tau[0], tau[1], tau[2]))

    def energy(self, q, qd) -> float:
        """Total mechanical energy ``1/2 qd^T M qd + U(q)``, J."""
        qd = np.asarray(qd, dtype=float)
        return 0.5 * qd @ self.mass_matrix(q) @ qd + self.potential(q)

    def potential(self, q) -> float:
        """Potential energy of gravity (payload included), J, zero at the base."""
        S = self._shape(q)
        return self.U0 + self.G2 * S[3] + self.G3 * S[5] + self.G3s * S[4]


N_GEOMETRY = len(ArmModel().geometry)           # l2, l3, h0
N_INERTIAL = len(ArmModel().inertial)
# the packed coefficients of an ArmEquations, as arguments of a compiled function (traced_model's arrays)
MODEL_PARAMS = {name: CArg(name, n)
                for name, n in (("geometry", N_GEOMETRY), ("inertial", N_INERTIAL), ("friction", ArmModel.n))}


def traced_model(model: type, trace: Trace, inertial: str = "inertial"):
    """A bare instance of ``model`` (:class:`ArmModel` or a subclass, not constructed)
    whose packed coefficients are the traced C arrays ``geometry``, ``inertial`` (as many entries as
    ``ArmModel().inertial``) and ``friction``, and whose trigonometry is :data:`~fmu_common.codegen.TRACE`'s: its
    equations run on tracer values throughout. The compiled function takes those of the arrays its
    equations read as arguments (:data:`MODEL_PARAMS`); ``inertial`` names the inertial array (two models in one
    function)."""
    traced = object.__new__(model)
    traced.geometry = trace.inputs("geometry", N_GEOMETRY)
    traced.inertial = trace.inputs(inertial, N_INERTIAL)
    traced.friction = trace.inputs("friction", model.n)
    traced.l2, traced.l3, traced.h0 = traced.geometry
    traced.xp = TRACE
    traced.trig = (TRACE.sin, TRACE.cos)
    return traced


@dataclass(frozen=True)
class ArmKernels:
    """How the compiled functions of the 3-joint arm are traced from the equations of ``model`` (:class:`ArmModel`
    or a subclass): the :attr:`ArmModel.kernels` that :mod:`fmu_plant.kernel` and :mod:`fmu_controller.law_kernel`
    generate the RK4 step, the tip and the control law of. Their coefficient arguments are the model's
    :attr:`~ArmEquations.step_args`, :attr:`~ArmEquations.tip_args` and :attr:`~ArmEquations.law_args`, the C
    arrays of :data:`MODEL_PARAMS` (``docs/architecture.md``, "What an arm provides")."""

    model: type = ArmModel
    n = ArmEquations.n
    task = ArmEquations.task
    prefix = "_arm_"                                 # the generated modules' names begin with it
    equations = "fmu_plant.arm.ArmEquations"         # the class the generated functions' docs name
    step_params = (MODEL_PARAMS["inertial"], MODEL_PARAMS["friction"])
    tip_params = (MODEL_PARAMS["geometry"],)
    law_params = (MODEL_PARAMS["geometry"], MODEL_PARAMS["inertial"], MODEL_PARAMS["friction"])
    unflat_pose = None                               # the compiled law's pose is the pose (nine floats)

    @property
    def name(self) -> str:
        """The model as errors name it."""
        return self.model.__name__

    @property
    def origin(self) -> str:
        """The equations the generated functions are traced from (their ``origin``)."""
        return f"{self.model.__module__}.{self.model.__qualname__}"

    law_origin = origin

    def traced(self, trace: Trace):
        """The model on traced coefficients (:func:`traced_model`)."""
        return traced_model(self.model, trace)

    @staticmethod
    def flat_pose(S) -> tuple:
        """The pose as the compiled law returns it: :meth:`~ArmEquations.shape`'s nine values as they are."""
        return S


ArmModel.kernels = ArmKernels(ArmModel)


class ArmBatch(ArmEquations):
    """``N`` arms at once: :class:`ArmEquations` on numpy arrays with one entry per case.

    The coefficients are those of ``ArmModel(p)`` for each ``p`` in ``params``,
    stacked; a singular pose is flagged per case (:meth:`check_pose` returns the
    mask), never raised for the batch.
    """

    xp = NUMPY

    def __init__(self, params: Sequence[ArmParams]) -> None:
        self.params = tuple(params)
        if not self.params:
            raise InvalidParameterError("a batch needs at least one parameter set")
        models = [ArmModel(p) for p in self.params]
        for name in self.COEFFICIENTS:
            setattr(self, name, np.array([getattr(m, name) for m in models]))
        self.friction = tuple(np.array([m.friction[i] for m in models]) for i in range(3))
        self.tau_max = tuple(np.array([m.tau_max[i] for m in models]) for i in range(3))
        self._pack()

    def __len__(self) -> int:
        return len(self.params)

    def check_pose(self, q1, q2, q3, S, tol) -> np.ndarray:
        """The per-case mask of singular poses (see :meth:`ArmEquations.is_singular`)."""
        return self.is_singular(S, tol)
