r"""A planar serial chain of ``n`` revolute joints with parallel axes, described as data.

Holds the description type (:class:`ChainDescription`, :class:`Link`, :class:`Joint`), its loader from the
folder of arm descriptions ``fmu_plant/arms/`` (:func:`load_description`), and the chain's kinematics and
dynamics for any ``n >= 1`` (:class:`ChainEquations`, written once over an array namespace ``xp``, and
:class:`ChainModel`, its vector methods with the names and shapes of :class:`fmu_plant.arm.ArmModel`;
:class:`ChainBatch`, many chains of one ``n`` at once, one entry per case), and :class:`ChainKernels` (how the
compiled functions are traced from the equations).
The derivation is in ``docs/model.md`` (section "A second arm described as data"); what an arm provides:
``docs/architecture.md``.

Imports :mod:`fmu_common` and numpy only.
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, REAL, bounded, check_fields
from fmu_common.codegen import TRACE, CArg, Trace
from fmu_common.errors import InvalidParameterError, SingularPoseError, UnreachablePoseError
from fmu_common.rules import Rule
from fmu_common.xp import MATH, NUMPY, ArrayNamespace

__all__ = ["Link", "Joint", "ChainDescription", "ARMS_DIR", "load_description", "carried_description",
           "parse_description", "com_rule", "parameter_names", "parameter_values", "ChainEquations", "ChainModel",
           "ChainBatch", "ChainKernels", "traced_chain", "chain_params", "LOAD_MODELS", "TASK"]

LOAD_MODELS = ("mass", "weight")
TASK = ("x", "z")
"""A planar chain's task coordinates: its tip's x and z in the vertical plane of its joints' motion."""
ARMS_DIR = Path(__file__).with_name("arms")
"""The folder of the arm descriptions (one TOML file per arm, named after the arm)."""


def _off_link(xp, com, length):
    return (com < 0.0) | (com > length)


def com_rule(com: str = "com", length: str = "length") -> Rule:
    """The condition no declared bound expresses: a link's centre of mass ``com`` lies on it, in ``[0, length]``
    (:class:`fmu_common.rules.Rule`, checked here and traced into a C unit's check); ``com``, ``length``: the
    parameters' names (``com[2]``, ``length[2]`` in a plant FMU)."""
    return Rule((com, length), _off_link, f"{{p}}{com} must lie on the link, in [0, {{p}}{length} = {{1}}] m, "
                "got {0}")


COM_RULE = com_rule()


@dataclass(frozen=True)
class Link:
    """One rigid link of a planar chain (SI units).

    Parameters
    ----------
    length : float
        Joint axis to the next joint axis (the last link: to the tip), m; > 0.
    mass : float
        Mass, kg; > 0.
    com : float or None
        Distance of the centre of mass from the link's proximal joint, along the link, m; in
        ``[0, length]``. ``None``: ``length / 2``.
    inertia : float or None
        Moment of inertia about the axis through the centre of mass parallel to the joint axes,
        kg m^2; >= 0. ``None``: a uniform slender rod, ``mass * length**2 / 12``.
    """

    length: float = bounded(bounds=POSITIVE)
    mass: float = bounded(bounds=POSITIVE)
    com: float | None = bounded(None, bounds=NON_NEGATIVE, optional=True)
    inertia: float | None = bounded(None, bounds=NON_NEGATIVE, optional=True)

    def __post_init__(self) -> None:
        check_fields(self)                   # the declared bounds (also the plant FMU's: fmu_plant.parameters)
        s = object.__setattr__
        com = self.length / 2.0 if self.com is None else self.com
        COM_RULE.check(com, self.length)
        s(self, "com", com)
        if self.inertia is None:
            s(self, "inertia", self.mass * self.length ** 2 / 12.0)


@dataclass(frozen=True)
class Joint:
    """One revolute joint: the link it drives turns about it relative to the previous link.

    Parameters
    ----------
    friction : float
        Viscous friction coefficient, N m s/rad; >= 0 (the friction torque is ``friction * qd``, the model
        of :meth:`fmu_plant.arm.ArmModel.friction_torque`).
    tau_max : float
        Actuator torque limit, N m; > 0.
    """

    friction: float = bounded(0.0, bounds=NON_NEGATIVE)
    tau_max: float = bounded(100.0, bounds=POSITIVE)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ChainDescription:
    """A planar serial chain in a vertical plane: the data one arm is made of.

    Joint ``i`` drives link ``i`` relative to link ``i - 1``; all axes are parallel and horizontal
    (normal to the x-z plane of the arm), gravity points along ``-z``.

    Parameters
    ----------
    name : str
        The arm's name (its file is ``fmu_plant/arms/<name>.toml``).
    links : tuple of Link
        From the base to the tip, ``n >= 1``.
    joints : tuple of Joint
        One per link, in the same order.
    g : float
        Gravitational acceleration, m/s^2; >= 0.
    base_height : float
        Height of the first joint axis above the base (z = 0), m.
    m_load : float
        Payload at the tip of the last link, kg; >= 0.
    load_model : {"mass", "weight"}
        ``mass``: a point mass at the tip (weight and inertia); ``weight``: its weight only, a
        constant downward force ``m_load * g`` at the tip (as :class:`fmu_plant.arm.ArmParams`).
    q0 : tuple of float or None
        The arm's start pose, rad (``n`` finite angles): the plant FMU's default ``q0`` and the start of the arm's
        scenarios. None: all zeros. Not part of the arm's physics (two descriptions that differ only here are
        equal).
    """

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    g: float = bounded(9.81, bounds=NON_NEGATIVE)
    base_height: float = bounded(0.0, bounds=REAL)
    m_load: float = bounded(0.0, bounds=NON_NEGATIVE)
    load_model: str = "mass"
    q0: tuple | None = field(default=None, compare=False)
    task: tuple[str, ...] = field(default=TASK, init=False)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "links", tuple(self.links))
        s(self, "joints", tuple(self.joints))
        if self.q0 is not None:
            q0 = tuple(self.q0) if isinstance(self.q0, (list, tuple)) else ()
            if len(q0) != len(self.links) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                     and math.isfinite(v) for v in q0):
                raise InvalidParameterError(f"arm {self.name!r}: q0 must be {len(self.links)} finite angles (one "
                                            f"per joint), got {self.q0!r}")
            s(self, "q0", tuple(float(v) for v in q0))
        if not self.links:
            raise InvalidParameterError(f"arm {self.name!r}: a chain needs at least one link")
        if len(self.joints) != len(self.links):
            raise InvalidParameterError(f"arm {self.name!r}: {len(self.links)} links need {len(self.links)} "
                                        f"joints, got {len(self.joints)}")
        for kind, items in (("link", self.links), ("joint", self.joints)):
            for i, item in enumerate(items):
                if not isinstance(item, Link if kind == "link" else Joint):
                    raise InvalidParameterError(f"arm {self.name!r}: {kind} {i + 1} is {item!r}, not a {kind}")
        check_fields(self)                   # g, base_height, m_load
        if self.load_model not in LOAD_MODELS:
            raise InvalidParameterError(f"load_model must be one of {LOAD_MODELS}, got {self.load_model!r}")

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.links)

    @property
    def m(self) -> int:
        """The number of task coordinates (the tip's x and z)."""
        return len(self.task)

    @property
    def start(self) -> tuple:
        """The start pose: :attr:`q0`, or ``n`` zeros."""
        return (0.0,) * self.n if self.q0 is None else self.q0

    # what every arm's description provides (docs/architecture.md, "What an arm provides")
    @property
    def arm(self) -> str:
        """The arm's name (its file ``fmu_plant/arms/<arm>.toml``)."""
        return self.name

    @property
    def tau_max(self) -> tuple:
        """The actuators' torque limits, one per joint, N m (the joints' ``tau_max``)."""
        return tuple(j.tau_max for j in self.joints)

    def model(self) -> ChainModel:
        """The model of this chain (:class:`ChainModel`)."""
        return ChainModel(self)

    @staticmethod
    def batch_model(cases) -> ChainBatch:
        """The model of the chains ``cases`` (each a :class:`ChainDescription`, of one ``n``) at once
        (:class:`ChainBatch`)."""
        return ChainBatch(cases)


_TOP_KEYS = {"name", "g", "base_height", "link", "joint", "payload", "start"}
_START_KEYS = {"q0"}
_PAYLOAD_KEYS = {"mass", "model"}


def _table(where: str, table, known: set) -> dict:
    if not isinstance(table, dict):
        raise InvalidParameterError(f"{where} must be a table, got {table!r}")
    unknown = sorted(set(table) - known)
    if unknown:
        raise InvalidParameterError(f"{where}: unknown key {unknown[0]!r}; known: {sorted(known)}")
    return table


def parse_description(data: Mapping, name: str | None = None) -> ChainDescription:
    """The :class:`ChainDescription` of a parsed TOML document (see ``fmu_plant/arms/planar2.toml``).

    Keys: ``name``, ``g``, ``base_height``, ``[[link]]`` (``length``, ``mass``, ``com``, ``inertia``),
    ``[[joint]]`` (``friction``, ``tau_max``), ``[payload]`` (``mass``, ``model``) and ``[start]`` (``q0``). An
    unknown key raises :class:`InvalidParameterError` naming it."""
    data = _table("the arm description", dict(data), _TOP_KEYS)
    name = str(data.get("name", name or "arm"))
    links = data.get("link", [])
    joints = data.get("joint", [])
    if not isinstance(links, list) or not isinstance(joints, list):
        raise InvalidParameterError(f"arm {name!r}: 'link' and 'joint' must be arrays of tables ([[link]], [[joint]])")
    payload = _table(f"arm {name!r}: [payload]", data.get("payload", {}), _PAYLOAD_KEYS)
    start = _table(f"arm {name!r}: [start]", data.get("start", {}), _START_KEYS)
    try:
        return ChainDescription(
            name=name,
            links=tuple(Link(**_table(f"arm {name!r}: link {i + 1}", t, {"length", "mass", "com", "inertia"}))
                        for i, t in enumerate(links)),
            joints=tuple(Joint(**_table(f"arm {name!r}: joint {i + 1}", t, {"friction", "tau_max"}))
                         for i, t in enumerate(joints)),
            g=data.get("g", 9.81), base_height=data.get("base_height", 0.0),
            m_load=payload.get("mass", 0.0), load_model=payload.get("model", "mass"), q0=start.get("q0"))
    except TypeError as exc:        # a required key missing (length or mass of a link)
        raise InvalidParameterError(f"arm {name!r}: {exc}") from None


def load_description(arm: str | Path) -> ChainDescription:
    """The description of ``arm``: a name of a file in :data:`ARMS_DIR` (``"planar2"``) or a path to a TOML file.

    Raises :class:`FileNotFoundError` naming the file and the known arms, :class:`InvalidParameterError`
    for a file that is no valid TOML or no valid description."""
    path = Path(arm)
    if path.suffix != ".toml":
        path = ARMS_DIR / f"{arm}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in ARMS_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no arm description {str(path)!r}; the arms in {ARMS_DIR}: {known}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InvalidParameterError(f"{path}: not valid TOML: {exc}") from None
    return parse_description(data, path.stem)


def carried_description(arm: str, search=None) -> str | Path:
    """The description file of ``arm`` that an FMU carries: the first ``fmu_plant/arms/<arm>.toml`` under a folder of
    ``search`` (default ``sys.path``, where pythonfmu puts the instance's resources first before it runs a slave
    script), else ``arm`` itself (the package's file, for :func:`load_description`). An instance reads its own
    resources, not those of the ``fmu_plant`` another FMU of the process imported first (perhaps removed since)."""
    import sys

    for d in sys.path if search is None else search:
        if isinstance(d, str):
            p = Path(d, "fmu_plant", "arms", f"{arm}.toml")
            if p.is_file():
                return p
    return arm


def parameter_names(n: int) -> tuple[str, ...]:
    """The names of a chain's parameters in the order of :func:`parameter_values` (a generated function's array):
    ``l_i, m_i, lc_i, I_i, friction_i`` for ``i = 1 .. n``, then ``g, m_load, base_height``."""
    return (*(f"{k}{i}" for k in ("l", "m", "lc", "I", "friction") for i in range(1, n + 1)),
            "g", "m_load", "base_height")


def parameter_values(d: ChainDescription) -> dict:
    """The values of :func:`parameter_names` of the description ``d``."""
    out = {}
    for key, attr in (("l", "length"), ("m", "mass"), ("lc", "com"), ("I", "inertia")):
        out.update({f"{key}{i + 1}": getattr(link, attr) for i, link in enumerate(d.links)})
    out.update({f"friction{i + 1}": j.friction for i, j in enumerate(d.joints)})
    out.update(g=d.g, m_load=d.m_load, base_height=d.base_height)
    return out


def _cross(a, b):
    """The planar cross product ``a_x b_z - a_z b_x`` (``perp(a) . b`` with ``perp(a) = (-a_z, a_x)``)."""
    return a[0] * b[1] - a[1] * b[0]


class ChainEquations:
    r"""The equations of a planar chain of ``n`` joints, written once over the array namespace ``xp``.

    Joint variables come as tuples of ``n`` scalars (floats, numpy arrays with one entry per case, or the
    tracer's values); results are tuples (``M`` a tuple of ``n`` rows). Every method is a pure function of its
    arguments and the coefficients the constructor sets (:meth:`set_coefficients`).

    Notation: absolute link angles :math:`\theta_k = \sum_{j \le k} q_j` and rates
    :math:`\omega_k = \sum_{j \le k} \dot q_j`, unit vectors :math:`u_k = (\cos\theta_k, \sin\theta_k)` in the
    (x, z) plane, joint origins :math:`o_1 = (0, h_0)`, :math:`o_{k+1} = o_k + l_k u_k`, the tip :math:`o_{n+1}`.
    The inertial bodies :math:`b` are the links (mass :math:`m_k` at :math:`c_k = o_k + l_{ck} u_k`, inertia
    :math:`I_k`) and the payload (mass :math:`m_L` at the tip, on link ``n``; :math:`m_L = 0` in ``weight``
    mode); the gravitational bodies are the links and :math:`m_W = m_{load}` at the tip. :math:`k_b` is the link
    a body is fixed to and :math:`r_{b,i} = p_b - o_i`; the column ``i`` of the body's Jacobian is
    :math:`\partial p_b / \partial q_i = \mathrm{perp}(r_{b,i})` for :math:`i \le k_b` (0 beyond), with
    :math:`\mathrm{perp}(x, z) = (-z, x)`. The optional ``F`` of the dynamics' terms is the pose's :meth:`frames`,
    if the caller has them (the forward and inverse dynamics evaluate the trigonometry once).
    """

    xp: ArrayNamespace = MATH
    SINGULAR_WHEN = "normalised manipulability below singular_tol"    # what task_singular tests, in words

    def set_coefficients(self, xp: ArrayNamespace, values: Mapping, n: int, mass) -> None:
        """Set the coefficients from ``values`` (a mapping of :func:`parameter_names`, floats or traced values);
        ``mass``: whether the payload is a point mass (else its weight only), a bool or a traced Boolean."""
        self.xp = xp
        self.n, self.m = n, len(TASK)
        idx = range(1, n + 1)
        self.lengths = tuple(values[f"l{i}"] for i in idx)
        self.masses = tuple(values[f"m{i}"] for i in idx)
        self.coms = tuple(values[f"lc{i}"] for i in idx)
        self.inertias = tuple(values[f"I{i}"] for i in idx)
        self.friction = tuple(values[f"friction{i}"] for i in idx)
        self.g, self.h0 = values["g"], values["base_height"]
        self.m_inertial = xp.where(mass, values["m_load"], 0.0)     # the payload's inertial mass m_L
        self.m_weight = values["m_load"]                            # its gravitational mass m_W
        last = n - 1
        # (link, distance from its proximal joint, mass, inertia at the centre of mass)
        self.bodies = (*zip(range(n), self.coms, self.masses, self.inertias),
                       (last, self.lengths[last], self.m_inertial, 0.0))
        self.weights = (*zip(range(n), self.coms, self.masses), (last, self.lengths[last], self.m_weight))

    # ------------------------------------------------------------------ kinematics
    def frames(self, q) -> tuple:
        r"""``(u, o)``: the links' unit vectors :math:`u_k` and the joint origins :math:`o_1 .. o_{n+1}`."""
        sin, cos = self.xp.sin, self.xp.cos
        u, o = [], [(0.0, self.h0)]
        theta = 0.0
        for k in range(self.n):
            theta = q[k] if k == 0 else theta + q[k]
            uk = (cos(theta), sin(theta))
            u.append(uk)
            x, z = o[-1]
            o.append((x + self.lengths[k] * uk[0], z + self.lengths[k] * uk[1]))
        return tuple(u), tuple(o)

    def rates(self, qd) -> tuple:
        r"""The absolute angular rates :math:`\omega_k = \sum_{j \le k} \dot q_j`."""
        out, w = [], 0.0
        for k in range(self.n):
            w = qd[k] if k == 0 else w + qd[k]
            out.append(w)
        return tuple(out)

    @staticmethod
    def point(u, o, link, a) -> tuple:
        """The point at distance ``a`` from joint ``link`` along that link: :math:`o_k + a u_k`."""
        return o[link][0] + a * u[link][0], o[link][1] + a * u[link][1]

    def tip_position(self, q) -> tuple:
        """The tip :math:`o_{n+1} = (x, z)`, m."""
        return self.frames(q)[1][-1]

    def jacobian_columns(self, u, o) -> tuple:
        r"""The task Jacobian's columns :math:`J_{:,i} = \mathrm{perp}(o_{n+1} - o_i)` (``n`` pairs)."""
        tx, tz = o[-1]
        return tuple((-(tz - o[i][1]), tx - o[i][0]) for i in range(self.n))

    def tip_velocity(self, q, qd) -> tuple:
        r"""The tip velocity :math:`J(q) \dot q = \sum_k l_k \omega_k\, \mathrm{perp}(u_k)`."""
        return self.link_velocity(self.frames(q)[0], self.rates(qd))

    def link_velocity(self, u, omega) -> tuple:
        r"""The tip velocity :math:`\sum_k l_k \omega_k\, \mathrm{perp}(u_k)` from the frames' unit vectors and
        the absolute rates (:meth:`tip_velocity` at a pose whose :meth:`frames` the caller has)."""
        vx = vz = 0.0
        for lk, w, (cx, sx) in zip(self.lengths, omega, u):
            lw = lk * w
            vx, vz = vx - lw * sx, vz + lw * cx
        return vx, vz

    def velocity_products(self, u, omega) -> tuple:
        r"""The joint origins' accelerations at :math:`\ddot q = 0`: :math:`\alpha_1 = 0`,
        :math:`\alpha_{k+1} = \alpha_k - l_k \omega_k^2 u_k` (``n + 1`` pairs; the last is :math:`\dot J \dot q`)."""
        out = [(0.0, 0.0)]
        for lk, w, (c, s) in zip(self.lengths, omega, u):
            ax, az = out[-1]
            lw2 = lk * w * w
            out.append((ax - lw2 * c, az - lw2 * s))
        return tuple(out)

    def jdot_qd(self, q, qd) -> tuple:
        r"""The velocity product :math:`\dot J(q, \dot q) \dot q = -\sum_k l_k \omega_k^2 u_k`."""
        u, _ = self.frames(q)
        return self.velocity_products(u, self.rates(qd))[-1]

    def minors(self, o) -> tuple:
        r"""The ``2 x 2`` minors of ``J``: :math:`\det J_{[i, j]} = (o_{n+1} - o_i) \times (o_{n+1} - o_j)`,
        ``i < j`` (for ``n = 2`` the one minor is :math:`\det J = l_1 l_2 \sin q_2`)."""
        tip = o[-1]
        r = [(tip[0] - oi[0], tip[1] - oi[1]) for oi in o[:-1]]
        return tuple(_cross(r[i], r[j]) for i in range(self.n) for j in range(i + 1, self.n))

    def manipulability(self, q):
        r"""Yoshikawa's :math:`\sqrt{\det J J^T}` (Cauchy-Binet: the root of the sum of the squared minors)
        over its largest value :math:`\sum_{i<j} l_i l_j`: in ``[0, 1]``, ``|sin q2|`` for ``n = 2``; 0 for
        ``n = 1`` (``J`` has rank 1 < 2)."""
        return self.pose_manipulability(self.frames(q)[1]) if self.n >= 2 else 0.0

    def pose_manipulability(self, o):
        """:meth:`manipulability` from the joint origins ``o`` of the pose's :meth:`frames` (``n >= 2``)."""
        scale = sum(self.lengths[i] * self.lengths[j] for i in range(self.n) for j in range(i + 1, self.n))
        return self.xp.sqrt(sum(d * d for d in self.minors(o))) / scale

    def is_singular(self, q, tol):
        """Whether ``J`` is within ``tol`` of losing rank: :meth:`manipulability` below ``tol``."""
        return self.manipulability(q) < tol

    def ik(self, x, z, down) -> tuple:
        r"""The closed-form inverse kinematics of a two-link chain, against ``xp``: ``(q1, q2, unreachable, d2)``
        for the tip at ``(x, z)`` on the elbow branch ``down`` (else up), ``d2`` the squared distance from the
        first joint. With :math:`c_2 = (d^2 - l_1^2 - l_2^2) / (2 l_1 l_2)`:
        :math:`q_2 = \pm \arccos c_2` (``down``: +), :math:`q_1 = \mathrm{atan2}(z - h_0, x) -
        \mathrm{atan2}(l_2 \sin q_2, l_1 + l_2 \cos q_2)`. An unreachable point gives zero angles."""
        xp = self.xp
        l1, l2 = self.lengths
        zz = z - self.h0
        d2 = x * x + zz * zz
        c2 = (d2 - l1 ** 2 - l2 ** 2) / (2.0 * l1 * l2)
        unreachable = (c2 < -1.0) | (c2 > 1.0) | (c2 != c2)

        def solve():
            q2 = xp.acos(c2) * xp.where(down, 1.0, -1.0)
            return xp.atan2(zz, x) - xp.atan2(l2 * xp.sin(q2), l1 + l2 * xp.cos(q2)), q2

        q1, q2 = xp.select((unreachable,), (lambda: (0.0, 0.0),), solve)
        return q1, q2, unreachable, d2

    # ------------------------------------------------------------------ dynamics
    def _arms(self, u, o, bodies) -> list:
        """Per body: ``(link, mass, inertia, p_b)`` of ``bodies`` (``inertia`` None for a gravitational body)."""
        out = []
        for body in bodies:
            link, a, mass = body[:3]
            out.append((link, mass, body[3] if len(body) > 3 else None, self.point(u, o, link, a)))
        return out

    @staticmethod
    def _r(p, o, i) -> tuple:
        return p[0] - o[i][0], p[1] - o[i][1]

    def mass_matrix(self, q, F=None) -> tuple:
        r"""The joint-space inertia matrix (``n`` rows of ``n``), from the kinetic energy
        :math:`T = \tfrac12 \sum_b (m_b |\dot p_b|^2 + I_b \omega_{k_b}^2)`:

        .. math:: M_{ij} = \sum_{b:\, k_b \ge \max(i, j)} \left(m_b\, r_{b,i} \cdot r_{b,j} + I_b\right)

        (:math:`\mathrm{perp}` preserves the dot product; the angular velocity of link ``k`` is
        :math:`\omega_k`, with unit partial derivatives along joints ``1 .. k``)."""
        u, o = self.frames(q) if F is None else F
        n = self.n
        M = [[0.0] * n for _ in range(n)]
        for link, mass, inertia, p in self._arms(u, o, self.bodies):
            r = [self._r(p, o, i) for i in range(link + 1)]
            for i in range(link + 1):
                for j in range(i, link + 1):
                    M[i][j] = M[i][j] + (mass * (r[i][0] * r[j][0] + r[i][1] * r[j][1]) + inertia)
        for i in range(n):
            for j in range(i):
                M[i][j] = M[j][i]
        return tuple(tuple(row) for row in M)

    def mass_matrix_derivatives(self, q) -> tuple:
        r"""``dM[i][j][l]`` = :math:`\partial M_{ij} / \partial q_l`, exactly:
        :math:`\partial r_{b,i} / \partial q_l = \mathrm{perp}(r_{b,\max(i,l)})` for :math:`l \le k_b` (0 beyond),
        so

        .. math:: \partial_l M_{ij} = \sum_{b:\, k_b \ge \max(i,j,l)} m_b
                  \left(r_{b,\max(i,l)} \times r_{b,j} + r_{b,\max(j,l)} \times r_{b,i}\right)."""
        u, o = self.frames(q)
        n = self.n
        d = [[[0.0] * n for _ in range(n)] for _ in range(n)]
        for link, mass, _, p in self._arms(u, o, self.bodies):
            r = [self._r(p, o, i) for i in range(link + 1)]
            for i in range(link + 1):
                for j in range(link + 1):
                    for m in range(link + 1):
                        term = _cross(r[max(i, m)], r[j]) + _cross(r[max(j, m)], r[i])
                        d[i][j][m] = d[i][j][m] + mass * term
        return tuple(tuple(tuple(row) for row in plane) for plane in d)

    def coriolis_matrix(self, q, qd) -> tuple:
        r"""The Coriolis/centrifugal matrix from the Christoffel symbols of ``M``:

        .. math:: C_{ij} = \sum_l \tfrac12 (\partial_l M_{ij} + \partial_j M_{il} - \partial_i M_{jl}) \dot q_l

        (with this choice :math:`\dot M - 2 C` is skew-symmetric)."""
        d = ChainEquations.mass_matrix_derivatives(self, q)
        n = self.n
        return tuple(tuple(sum(0.5 * (d[i][j][m] + d[i][m][j] - d[j][m][i]) * qd[m] for m in range(n))
                           for j in range(n)) for i in range(n))

    def coriolis(self, q, qd, F=None) -> tuple:
        r"""The Coriolis and centrifugal torques :math:`C(q, \dot q) \dot q`, in the exact form of the
        velocity products: the equations of motion are :math:`\sum_b m_b J_b^T \ddot p_b` plus the links'
        rotational terms :math:`I_k \dot\omega_k`, which have no velocity product in a plane, so

        .. math:: (C \dot q)_i = \sum_{b:\, k_b \ge i} m_b\, r_{b,i} \times \beta_b, \quad
                  \beta_b = \alpha_{k_b} - l_{cb}\, \omega_{k_b}^2 u_{k_b}

        with :math:`\alpha` of :meth:`velocity_products` (:math:`\beta_b = \dot J_b \dot q`). Equal to
        :meth:`coriolis_matrix` times ``qd`` (tested)."""
        u, o = self.frames(q) if F is None else F
        omega = self.rates(qd)
        alpha = self.velocity_products(u, omega)
        h = [0.0] * self.n
        for link, a, mass, _ in self.bodies:
            p = self.point(u, o, link, a)
            aw2 = a * omega[link] * omega[link]
            beta = (alpha[link][0] - aw2 * u[link][0], alpha[link][1] - aw2 * u[link][1])
            for i in range(link + 1):
                h[i] = h[i] + mass * _cross(self._r(p, o, i), beta)
        return tuple(h)

    def gravity(self, q, F=None) -> tuple:
        r"""The gravity torques :math:`g(q) = \partial U / \partial q` of
        :math:`U = g \sum_b m_b z_b` over the gravitational bodies (the payload's weight included):
        :math:`\partial z_b / \partial q_i = (r_{b,i})_x`, so
        :math:`g_i = g \sum_{b:\, k_b \ge i} m_b (p_b - o_i)_x`."""
        u, o = self.frames(q) if F is None else F
        out = [0.0] * self.n
        for link, a, mass in self.weights:
            px = self.point(u, o, link, a)[0]
            for i in range(link + 1):
                out[i] = out[i] + mass * (px - o[i][0])
        return tuple(self.g * v for v in out)

    def potential(self, q):
        """The potential energy of gravity :math:`U = g \\sum_b m_b z_b` (payload included), J, zero at the base."""
        u, o = self.frames(q)
        return self.g * sum(mass * self.point(u, o, link, a)[1] for link, a, mass in self.weights)

    def friction_torque(self, qd) -> tuple:
        """The viscous friction torques ``V qd`` (``V = diag(friction)``), the model of the 3-joint arm."""
        return tuple(f * w for f, w in zip(self.friction, qd))

    def solve_spd(self, M, b) -> tuple:
        r"""Solve :math:`M x = b` for a symmetric positive definite ``M`` by :math:`L D L^T` (no pivoting, no
        square root: plain arithmetic, traced as it is)."""
        n = self.n
        L = [[0.0] * n for _ in range(n)]
        D = [0.0] * n
        for j in range(n):
            D[j] = M[j][j] - sum(L[j][k] * L[j][k] * D[k] for k in range(j))
            for i in range(j + 1, n):
                L[i][j] = (M[i][j] - sum(L[i][k] * L[j][k] * D[k] for k in range(j))) / D[j]
        y = [0.0] * n
        for i in range(n):
            y[i] = b[i] - sum(L[i][k] * y[k] for k in range(i))
        x = [0.0] * n
        for i in reversed(range(n)):
            x[i] = y[i] / D[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))
        return tuple(x)

    def forward_dynamics(self, q, qd, tau, F=None) -> tuple:
        r"""Joint accelerations :math:`\ddot q = M^{-1} (\tau - V \dot q - C \dot q - g)` (no saturation);
        ``F``: the pose's :meth:`frames`, if the caller has them."""
        F = self.frames(q) if F is None else F          # the trigonometry once
        M = ChainEquations.mass_matrix(self, q, F)
        h, g = ChainEquations.coriolis(self, q, qd, F), ChainEquations.gravity(self, q, F)
        f = ChainEquations.friction_torque(self, qd)
        return self.solve_spd(M, tuple(t - fi - hi - gi for t, fi, hi, gi in zip(tau, f, h, g)))

    def inverse_dynamics(self, q, qd, qdd, F=None) -> tuple:
        r"""Joint torques :math:`\tau = M \ddot q + C \dot q + g + V \dot q` (eq. 1 of the paper, ``n`` joints);
        ``F``: the pose's :meth:`frames`, if the caller has them."""
        F = self.frames(q) if F is None else F          # the trigonometry once
        M = ChainEquations.mass_matrix(self, q, F)
        h, g = ChainEquations.coriolis(self, q, qd, F), ChainEquations.gravity(self, q, F)
        f = ChainEquations.friction_torque(self, qd)
        return tuple(sum(Mi[j] * qdd[j] for j in range(self.n)) + hi + gi + fi
                     for Mi, hi, gi, fi in zip(M, h, g, f))

    def joint_acceleration(self, *x) -> tuple:
        """:meth:`forward_dynamics` on ``3 n`` scalars ``q_1 .. q_n, qd_1 .. qd_n, tau_1 .. tau_n``, optionally
        followed by the pose's :meth:`frames` (the protocol of :meth:`fmu_plant.arm.ArmEquations.joint_acceleration`,
        sized by the chain)."""
        n = self.n
        F = x[3 * n] if len(x) > 3 * n else None
        return ChainEquations.forward_dynamics(self, x[:n], x[n:2 * n], x[2 * n:3 * n], F)

    def tip(self, *x) -> tuple:
        """Tip position and velocity ``((x, z), (vx, vz))`` at the state ``q_1 .. q_n, qd_1 .. qd_n``."""
        n = self.n
        return ChainEquations.tip_position(self, x[:n]), ChainEquations.tip_velocity(self, x[:n], x[n:2 * n])

    # ------------------------------------------------------------------ the task-space law's model
    def pose(self, q) -> tuple:
        """The pose ``P`` the other methods of the law's model take: the :meth:`frames` of ``q``."""
        return ChainEquations.frames(self, q)

    def task_kinematics(self, P, qd) -> tuple:
        r"""``(p, v, a0)``: the tip :math:`p(q) = (x, z)`, :math:`v = J(q) \dot q` and :math:`\dot J \dot q`
        (:meth:`link_velocity`, :meth:`velocity_products`) at the pose ``P``."""
        u, o = P
        omega = self.rates(qd)
        return o[-1], self.link_velocity(u, omega), self.velocity_products(u, omega)[-1]

    def task_position(self, P) -> tuple:
        """The tip :math:`p(q) = (x, z)` at the pose ``P`` (:meth:`pose`), m."""
        return P[1][-1]

    def task_singular(self, P, tol):
        """Whether ``J`` is within ``tol`` of losing rank at the pose ``P`` (:meth:`is_singular`)."""
        return self.pose_manipulability(P[1]) < tol

    def task_solve(self, P, x) -> tuple:
        r""":math:`J(q)^{-1} x` of a two-joint chain at a regular pose ``P`` (Cramer's rule; the columns of
        :meth:`jacobian_columns`, :math:`\det J = J_{11} J_{22} - J_{12} J_{21}`)."""
        if self.n != 2:
            raise ValueError(f"J of a {self.n}-joint chain is not square: the law's J^-1 needs n = m = 2")
        (j11, j21), (j12, j22) = self.jacobian_columns(*P)
        x1, x2 = x
        det = j11 * j22 - j12 * j21
        return (j22 * x1 - j12 * x2) / det, (j11 * x2 - j21 * x1) / det

    def task_torque(self, q, qd, P, a) -> tuple:
        r"""The inverse dynamics :math:`M(q) a + C(q, \dot q) \dot q + g(q) + V \dot q` at the pose ``P``."""
        return ChainEquations.inverse_dynamics(self, q, qd, a, P)

    def task_gravity(self, q, P) -> tuple:
        """The gravity torques ``g(q)`` at the pose ``P`` (:meth:`gravity`)."""
        return ChainEquations.gravity(self, q, P)

    def capture_velocities(self, empty, q, qd) -> tuple:
        r"""The velocities :math:`M^{-1} M_{empty} \dot q` of this chain (the payload attached) after a perfectly
        inelastic capture at the pose ``q`` from the velocities ``qd`` of ``empty``, the chain without it
        (:func:`fmu_plant.integration.capture`): the momentum :math:`M_{empty} \dot q`, then :meth:`solve_spd`."""
        n = self.n
        Me = ChainEquations.mass_matrix(empty, q)
        p = tuple(sum(Me[i][j] * qd[j] for j in range(n)) for i in range(n))     # momentum before
        return self.solve_spd(ChainEquations.mass_matrix(self, q), p)

    def kinetic_energy(self, q, qd):
        r""":math:`\tfrac12 \dot q^T M(q) \dot q`, J."""
        M = ChainEquations.mass_matrix(self, q)
        return 0.5 * sum(qd[i] * sum(M[i][j] * qd[j] for j in range(self.n)) for i in range(self.n))

    def saturate(self, tau) -> tuple:
        """Clip torques to the actuator limits ``+-tau_max``."""
        return tuple(self.xp.clip(t, -m, m) for t, m in zip(tau, self.tau_max))


def traced_chain(n: int, trace: Trace, params: str = "params") -> ChainEquations:
    """A bare :class:`ChainEquations` of ``n`` joints whose coefficients are the traced C array ``params``
    (:func:`parameter_names` order) and the flag ``mass`` (1.0: the payload is a point mass, 0.0: its weight only),
    evaluated with :data:`~fmu_common.codegen.TRACE`."""
    names = parameter_names(n)
    traced = object.__new__(ChainEquations)
    traced.set_coefficients(TRACE, dict(zip(names, trace.inputs(params, len(names)))), n, trace.flag("mass"))
    return traced


def chain_params(n: int) -> tuple[CArg, ...]:
    """The coefficient arguments of a compiled function of the ``n``-joint chain: ``params``
    (:func:`parameter_names`) and ``mass`` (:attr:`ChainModel.kernel_args`)."""
    return CArg("params", len(parameter_names(n))), CArg("mass")


@dataclass(frozen=True)
class ChainKernels:
    """How the compiled functions of a chain of ``n`` joints are traced from :class:`ChainEquations` (one set of
    functions for every description of that ``n``, the parameters an array argument): the
    :attr:`ChainModel.kernels` that :mod:`fmu_plant.kernel` and :mod:`fmu_controller.law_kernel` generate the RK4
    step, the tip and the control law of. Their coefficient arguments are the model's ``kernel_args``
    (``docs/architecture.md``, "What an arm provides")."""

    n: int
    task = TASK
    origin = equations = "fmu_plant.chain.ChainEquations"   # traced from; the generated functions' docs name it

    @property
    def prefix(self) -> str:
        """The generated modules' names begin with it."""
        return f"_chain{self.n}_"

    @property
    def name(self) -> str:
        """The chain as errors name it."""
        return f"the {self.n}-joint chain"

    @property
    def law_origin(self) -> str:
        return f"{self.origin} of {self.n} joints"

    @property
    def step_params(self) -> tuple[CArg, ...]:
        return chain_params(self.n)

    tip_params = law_params = step_params

    def traced(self, trace: Trace) -> ChainEquations:
        """The chain on traced coefficients (:func:`traced_chain`)."""
        return traced_chain(self.n, trace)

    @staticmethod
    def flat_pose(P) -> tuple:
        """The pose ``(u, o)`` (:meth:`ChainEquations.pose`, tuples of pairs) as the compiled law returns it:
        flattened."""
        return tuple(c for part in P for pair in part for c in pair)

    def unflat_pose(self, P) -> tuple:
        """The pose ``(u, o)`` of the compiled law's flattened one (:meth:`flat_pose`)."""
        n2 = 2 * self.n
        return tuple(zip(P[0:n2:2], P[1:n2:2])), tuple(zip(P[n2::2], P[n2 + 1::2]))


class ChainModel(ChainEquations):
    """A planar chain's kinematics and dynamics for one description: the methods of
    :class:`fmu_plant.arm.ArmModel` on vectors (numpy), sized by the description (``n`` joints, ``m = 2``).

    With ``xp = NUMPY`` the same methods take a batch of states, ``q`` of shape ``(n, N)``, and return arrays
    with a trailing axis of ``N`` cases (the parameters are the description's, the same for all cases).

    :attr:`kernels` says how the compiled functions of these equations are traced (:class:`ChainKernels` of
    ``n``); a subclass has other equations, so it has none (None: the Python path) unless it sets its own.
    """

    kernels_of = ChainKernels          # the kernels of n joints (None: none)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if "kernels_of" not in cls.__dict__:
            cls.kernels_of = None

    def __init__(self, description: ChainDescription, xp: ArrayNamespace = MATH) -> None:
        self.description = d = description
        values = parameter_values(d)
        self.set_coefficients(xp, values, d.n, d.load_model == "mass")
        self.tau_max = tuple(j.tau_max for j in d.joints)
        # the coefficients as a generated function takes them (fmu_plant.chain_kernel.traced_chain's params)
        self.coefficient_values = tuple(values[k] for k in parameter_names(d.n))
        # the arguments of the traced functions (fmu_plant.chain_kernel): the parameter array and the payload flag
        self.kernel_args = (tuple(values[k] for k in parameter_names(d.n)), 1.0 if d.load_model == "mass" else 0.0)
        self.kernels = None if self.kernels_of is None else self.kernels_of(d.n)
        # the coefficient arguments of its compiled RK4 step and control law (fmu_plant.chain_kernel.rk4_function,
        # fmu_controller.law_kernel.law_source): the same
        self.step_args = self.law_args = self.kernel_args

    def __repr__(self) -> str:
        return f"ChainModel({self.description.name!r}, n={self.n})"

    @property
    def tip_args(self) -> tuple:
        """The coefficient arguments of the compiled tip (:func:`fmu_plant.chain_kernel.tip_function`)."""
        return self.kernel_args

    def without_payload(self) -> ChainModel:
        """The same chain carrying nothing (``m_load = 0``): the plant's arm while the gripper is open."""
        return ChainModel(replace(self.description, m_load=0.0), self.xp)

    def _vec(self, v, size=None) -> tuple:
        size = self.n if size is None else size
        if len(v) != size:
            raise InvalidParameterError(f"{self.description.name}: expected {size} values, got {len(v)}")
        if self.xp is MATH:
            return tuple(float(x) for x in v)
        return tuple(np.asarray(x, dtype=float) for x in v)

    def mass_matrix(self, q) -> np.ndarray:
        """``M(q)``, ``n x n`` symmetric positive definite (see :meth:`ChainEquations.mass_matrix`)."""
        return np.array(ChainEquations.mass_matrix(self, self._vec(q)))

    def mass_matrix_derivatives(self, q) -> np.ndarray:
        """``dM[i, j, l] = dM_ij / dq_l``, ``n x n x n``."""
        return np.array(ChainEquations.mass_matrix_derivatives(self, self._vec(q)))

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """``C(q, qd)`` from the Christoffel symbols, ``n x n``."""
        return np.array(ChainEquations.coriolis_matrix(self, self._vec(q), self._vec(qd)))

    def coriolis(self, q, qd) -> np.ndarray:
        """``C(q, qd) qd``, ``n`` torques."""
        return np.array(ChainEquations.coriolis(self, self._vec(q), self._vec(qd)))

    def gravity(self, q) -> np.ndarray:
        """``g(q)``, ``n`` torques (payload weight included)."""
        return np.array(ChainEquations.gravity(self, self._vec(q)))

    def friction_torque(self, qd) -> np.ndarray:
        """Viscous friction torques ``V qd``."""
        return np.array(ChainEquations.friction_torque(self, self._vec(qd)))

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """``qdd = M^-1 (tau - V qd - C qd - g)`` (no saturation)."""
        return np.array(ChainEquations.forward_dynamics(self, self._vec(q), self._vec(qd), self._vec(tau)))

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """``tau = M qdd + C qd + g + V qd``."""
        return np.array(ChainEquations.inverse_dynamics(self, self._vec(q), self._vec(qd), self._vec(qdd)))

    def tip_position(self, q) -> np.ndarray:
        """Tip position ``(x, z)`` in base coordinates, m."""
        return np.array(ChainEquations.tip_position(self, self._vec(q)))

    def tip_velocity(self, q, qd) -> np.ndarray:
        """Tip velocity ``J(q) qd``, m/s."""
        return np.array(ChainEquations.tip_velocity(self, self._vec(q), self._vec(qd)))

    def jdot_qd(self, q, qd) -> np.ndarray:
        """The velocity product ``Jdot(q, qd) qd`` (the tip's acceleration at zero qdd)."""
        return np.array(ChainEquations.jdot_qd(self, self._vec(q), self._vec(qd)))

    def jacobian(self, q) -> np.ndarray:
        """The task Jacobian ``J = d(x, z)/dq``, ``2 x n``."""
        u, o = self.frames(self._vec(q))
        return np.array(self.jacobian_columns(u, o)).swapaxes(0, 1)

    def jacobian_det(self, q) -> float:
        """``det J`` of a square chain (``n = 2``: ``l1 l2 sin q2``)."""
        if self.n != self.m:
            raise InvalidParameterError(f"{self.description.name}: det J needs n = m = 2 joints, the chain has "
                                        f"{self.n}")
        return self.minors(self.frames(self._vec(q))[1])[0]

    def manipulability(self, q):
        """The normalised manipulability (see :meth:`ChainEquations.manipulability`)."""
        return ChainEquations.manipulability(self, self._vec(q))

    def check_pose(self, q, tol: float = 1e-3) -> bool:
        """Raise :class:`SingularPoseError` naming the pose if ``J`` is within ``tol`` of losing rank; else False."""
        return self.check_task_pose(q, None, tol)

    def check_task_pose(self, q, P, tol) -> bool:
        """:meth:`check_pose` at ``q`` whose pose (:meth:`ChainEquations.pose`) is ``P`` (None: from ``q``);
        with ``xp = NUMPY`` the per-case mask, never raised."""
        w = ChainEquations.manipulability(self, self._vec(q)) if P is None or self.n < 2 else \
            self.pose_manipulability(P[1])
        if self.xp is MATH and w < tol:
            pose = ", ".join(f"{float(v):.6g}" for v in q)
            raise SingularPoseError(f"singular pose q = ({pose}) rad: manipulability {w:.3e} < {tol:.3e}, "
                                    f"J has lost rank")
        return w < tol

    def solve_jacobian(self, q, w, tol: float = 1e-3) -> np.ndarray:
        """Solve ``J(q) x = w``: for ``n = 2`` exactly (Cramer), for ``n > 2`` the minimum-norm solution
        ``J^T (J J^T)^-1 w``; raises :class:`SingularPoseError` near a singular pose."""
        self.check_pose(q, tol)
        J = self.jacobian(q)
        w = np.asarray(self._vec(w, self.m))
        if self.n == 2:
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            return np.array([(J[1, 1] * w[0] - J[0, 1] * w[1]) / det, (J[0, 0] * w[1] - J[1, 0] * w[0]) / det])
        return J.T @ np.linalg.solve(J @ J.T, w)

    def inverse_kinematics(self, p, elbow: str = "up") -> np.ndarray:
        """Joint angles that put the tip at ``p = (x, z)`` (closed form, two-link chains).

        Parameters
        ----------
        p : 2 floats
            Tip position in base coordinates, m.
        elbow : {"up", "down"}
            ``up``: the elbow above the line from the first joint to the tip (``q2 < 0``); ``down``: below it.
        """
        if elbow not in ("up", "down"):
            raise InvalidParameterError(f"elbow must be 'up' or 'down', got {elbow!r}")
        if self.n != 2:
            raise InvalidParameterError(f"{self.description.name}: the closed-form inverse kinematics is for two "
                                        f"links; a chain of {self.n} is "
                                        f"{'redundant' if self.n > 2 else 'not able to reach a plane'} for (x, z)")
        x, z = self._vec(p, 2)
        q1, q2, unreachable, d2 = self.ik(x, z, elbow == "down")
        if unreachable:
            l1, l2 = self.lengths
            raise UnreachablePoseError(f"p = {tuple(p)} is at distance {math.sqrt(d2):.6g} m from the first joint; "
                                       f"the arm reaches [{abs(l1 - l2):.6g}, {l1 + l2:.6g}] m")
        return np.array([q1, q2])

    def potential(self, q):
        """Potential energy of gravity (payload included), J, zero at the base."""
        return ChainEquations.potential(self, self._vec(q))

    def energy(self, q, qd):
        """Total mechanical energy ``1/2 qd^T M qd + U(q)``, J."""
        q, qd = self._vec(q), self._vec(qd)
        return self.kinetic_energy(q, qd) + ChainEquations.potential(self, q)

    def saturate(self, tau) -> tuple:
        """Clip torques to the actuator limits ``+-tau_max``: a tuple (of floats, or of arrays for a batch), as
        :meth:`fmu_plant.arm.ArmEquations.saturate` (the plant's applied torque)."""
        return ChainEquations.saturate(self, self._vec(tau))


class ChainBatch(ChainEquations):
    """``N`` chains of one number of joints at once: :class:`ChainEquations` on numpy arrays with one entry per
    case (the counterpart of :class:`fmu_plant.arm.ArmBatch`).

    The coefficients are those of ``ChainModel(d)`` for each ``d`` in ``descriptions``, stacked (each
    coefficient an array of ``N``); the chains may differ in every parameter (lengths, masses, centres of
    mass, inertias, friction, torque limits, gravity, base height, payload and its model) but not in ``n``.
    A singular pose is flagged per case (:meth:`check_task_pose` returns the mask), never raised.
    """

    def __init__(self, descriptions) -> None:
        self.descriptions = ds = tuple(descriptions)
        if not ds:
            raise InvalidParameterError("a batch needs at least one arm description")
        for i, d in enumerate(ds):
            if not isinstance(d, ChainDescription):
                raise InvalidParameterError(f"case {i}: a batch of chains takes ChainDescriptions, got "
                                            f"{type(d).__name__}")
            if d.n != ds[0].n:
                raise InvalidParameterError(f"a batch of chains needs one number of joints: case 0 "
                                            f"({ds[0].name!r}) has {ds[0].n}, case {i} ({d.name!r}) has {d.n}")
        n = ds[0].n
        values = [parameter_values(d) for d in ds]
        self.set_coefficients(NUMPY, {k: np.array([v[k] for v in values], dtype=float) for k in parameter_names(n)},
                              n, np.array([d.load_model == "mass" for d in ds]))
        self.tau_max = tuple(np.array([d.joints[j].tau_max for d in ds], dtype=float) for j in range(n))

    def __len__(self) -> int:
        return len(self.descriptions)

    def __repr__(self) -> str:
        return f"ChainBatch({len(self)} chains, n={self.n})"

    def check_task_pose(self, q, P, tol):
        """The per-case mask of singular poses (:meth:`ChainEquations.task_singular`), never raised."""
        return self.task_singular(P, tol)
