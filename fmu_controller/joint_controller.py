r"""Joint-space baselines: the task-space reference turned into a joint reference (closed-form inverse kinematics on one
elbow branch, ``qd_ref = J^-1 v_ref``, ``qdd_ref = J^-1 (a_ref - Jdot qd_ref)``) and each joint controlled on its own
error by one of two laws, ``pid`` (no model, tuned for the worst case by :func:`tune_pid`) or ``computed-torque``
(the task-space controller's nominal model). The laws and the tuning: ``docs/comparison.md``, "The four
controllers".

Imports: :mod:`fmu_common.bounds`, :mod:`fmu_common.xp`, :mod:`fmu_controller.controller`, :mod:`fmu_plant.arm`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


from fmu_common.bounds import NON_NEGATIVE, POSITIVE, Bounds, bounded, check_fields
from fmu_common.xp import MATH, ArrayNamespace
from fmu_controller.controller import INPUTS, SampledIntegrator
from fmu_plant.arm import (ArmEquations, ArmModel, ArmParams, InvalidParameterError, SingularPoseError, all_finite,
                           check_inputs, checked_replace, exceeds)

__all__ = ["JointControllerConfig", "JointControllerCore", "tune_pid", "worst_inertia", "pid_gains",
           "computed_torque_gains", "tuning_inertia", "reference_rates", "joint_command", "wrap", "WORKSPACE", "LAWS"]

LAWS = ("pid", "computed-torque")
GAIN = Bounds(min=0.0, optional=True)   # a given gain (None: tuned)

# Tip positions that cover exp1 (the square on the conveyor, x = 1.0, y -0.25..0.35,
# z 0.65..0.95) and exp2 (the lift at x = 0.8, z 0.6..1.6), on which the PID is tuned.
WORKSPACE = tuple((x, y, z) for x in (0.7, 0.8, 0.9, 1.0) for y in (-0.3, 0.0, 0.2, 0.4)
                  for z in (0.55, 0.8, 1.05, 1.3, 1.6))


def wrap(xp: ArrayNamespace, a):
    """The angle ``a`` wrapped to ``(-pi, pi]``: ``atan2(sin a, cos a)``."""
    return xp.atan2(xp.sin(a), xp.cos(a))


def worst_inertia(arm: ArmEquations, points, down) -> tuple:
    """``(M11, M22, M33, on_axis)``: the largest diagonal inertias of ``arm`` over the reachable ``points``
    on the elbow branch ``down`` (else up), from 0.0 (a point it cannot reach is skipped), and whether a
    point lies on the waist axis (where the inverse kinematics is undefined)."""
    xp = arm.xp
    worst, on_axis = (0.0, 0.0, 0.0), False
    for p in points:
        _, q2, q3, axis, unreachable, _, _ = arm.ik(*p, down)
        m11, m22, _, m33 = arm.dynamics_terms(q2, q3, 0.0, 0.0, 0.0)[:4]
        worst = xp.select((unreachable,), (lambda w=worst: w,), lambda w=worst, m=(m11, m22, m33): tuple(
            xp.maximum(a, b) for a, b in zip(w, m)))
        on_axis = on_axis | axis
    return (*worst, on_axis)


def pid_gains(worst, omega, zeta) -> tuple:
    r""":func:`tune_pid`'s gains from the worst inertias: :math:`K_p = \omega^2 M`, :math:`K_d = 2\zeta\omega M`,
    :math:`K_i = M\omega^3/(10\zeta)` per joint."""
    return (tuple(omega ** 2 * m for m in worst), tuple(2 * zeta * omega * m for m in worst),
            tuple(m * omega ** 3 / (10 * zeta) for m in worst))


def computed_torque_gains(omega, zeta, n: int = ArmEquations.n) -> tuple:
    """Computed torque's gains ``(kp, kd, ki)`` per joint (``n``, the paper arm's): ``omega^2``, ``2 zeta omega``,
    ``omega^3/(10 zeta)``."""
    w, z = omega, zeta
    return (w * w,) * n, (2 * z * w,) * n, (w ** 3 / (10 * z),) * n


def tune_pid(nominal: ArmParams, m_load_max: float = 20.0, omega: float = 10.0, zeta: float = 1 / math.sqrt(2),
             elbow: str = "up", points=WORKSPACE) -> tuple[tuple, tuple, tuple]:
    r"""Worst-case PID gains ``(kp, kd, ki)`` per joint.

    For each joint the largest ``M_ii`` over the reachable ``points`` (with no
    payload and with ``m_load_max`` at the tip) gives
    :math:`K_p = \omega^2 M`, :math:`K_d = 2\zeta\omega M`,
    :math:`K_i = M\omega^3/(10\zeta)` (the paper's rule ``g^2/(5 g_v)`` on the
    normalised loop), so that each joint, as a lone inertia, has at least the
    designed bandwidth and damping everywhere.
    """
    def arm(m):
        return ArmModel(replace(nominal, m_load=m, load_model="mass"))

    *worst, on_axis, reachable = tuning_inertia(MATH, arm, float(m_load_max), points, elbow == "down")
    if on_axis:                     # the first point on the waist axis raises, naming itself
        for p in points:
            arm(0.0).inverse_kinematics(p, elbow=elbow) if math.hypot(p[0], p[1]) < 1e-12 else None
    if not reachable:
        raise InvalidParameterError("no point of the tuning workspace is reachable")
    return pid_gains(worst, omega, zeta)


def tuning_inertia(xp: ArrayNamespace, arm, m_load_max, points, down) -> tuple:
    """``(M11, M22, M33, on_axis, reachable)``: :func:`worst_inertia` of ``arm(0.0)`` and ``arm(m_load_max)``
    (``arm(m)``: the nominal arm with ``m`` as point mass at the tip), the worse of the two per joint, whether
    a point lies on the waist axis and whether every joint's worst inertia is > 0 (a point was reachable)."""
    *worst, on_axis = worst_inertia(arm(0.0), points, down)
    *loaded, loaded_on_axis = worst_inertia(arm(m_load_max), points, down)
    w1, w2, w3 = (xp.maximum(a, b) for a, b in zip(worst, loaded))
    return w1, w2, w3, on_axis | loaded_on_axis, (w1 > 0.0) & (w2 > 0.0) & (w3 > 0.0)


@dataclass(frozen=True)
class JointControllerConfig:
    """Parameters of the joint-space baselines (see the module docstring).

    ``kp``, ``kd``, ``ki``: per-joint gains; ``None`` takes :func:`tune_pid` (pid)
    or ``omega^2``, ``2 zeta omega``, ``omega^3/(10 zeta)`` (computed-torque).
    """

    law: str = "pid"
    elbow: str = "up"
    omega: float = bounded(10.0, bounds=POSITIVE)
    zeta: float = bounded(1 / math.sqrt(2), bounds=POSITIVE)
    m_load_max: float = bounded(20.0, bounds=NON_NEGATIVE)
    kp: tuple = bounded((None,) * ArmEquations.n, bounds=GAIN, size=ArmEquations.n)
    kd: tuple = bounded((None,) * ArmEquations.n, bounds=GAIN, size=ArmEquations.n)
    ki: tuple = bounded((None,) * ArmEquations.n, bounds=GAIN, size=ArmEquations.n)
    integral: tuple = (True,) * ArmEquations.n
    feedforward: bool = True
    tau_max: tuple = bounded((500.0,) * ArmEquations.n, bounds=POSITIVE, size=ArmEquations.n)
    anti_windup: bool = True
    singular_tol: float = bounded(1e-3, min=0.0, max=1.0, min_exclusive=True)   # 1 rejects every pose but one
    nominal: ArmParams = field(default_factory=ArmParams)

    def __post_init__(self):
        if self.law not in LAWS:
            raise InvalidParameterError(f"law must be one of {LAWS}, got {self.law!r}")
        if self.elbow not in ("up", "down"):
            raise InvalidParameterError(f"elbow must be 'up' or 'down', got {self.elbow!r}")
        check_fields(self)                       # the declared bounds (also the FMU's: JOINT_CONTROLLER_TABLE)
        v = tuple(self.integral)
        if len(v) != ArmEquations.n:
            raise InvalidParameterError(f"integral must have {ArmEquations.n} entries, got {v!r}")
        object.__setattr__(self, "integral", v)
        self.gains()

    def with_updates(self, **changes) -> JointControllerConfig:
        return checked_replace(self, "controller", changes)

    def gains(self) -> tuple[tuple, tuple, tuple]:
        try:
            if self.law == "pid":
                auto = tune_pid(self.nominal, self.m_load_max, self.omega, self.zeta, self.elbow)
            else:
                auto = computed_torque_gains(self.omega, self.zeta)
        except (OverflowError, ZeroDivisionError):           # omega^3 / zeta beyond the floats
            auto = ((math.inf,),)
        if not all(math.isfinite(g) for gains in auto for g in gains):
            raise InvalidParameterError(f"omega = {self.omega!r}, zeta = {self.zeta!r} give gains beyond the "
                                        f"floating-point range")
        return tuple(tuple(a if g is None else float(g) for g, a in zip(given, dflt))
                     for given, dflt in zip((self.kp, self.kd, self.ki), auto))


@dataclass(slots=True)
class JointControlOutput:
    tau: tuple        # commanded joint torques, N m
    e: tuple          # task position error p(q) - p_ref (nominal kinematics), m
    ed: tuple         # task velocity error, m/s
    q_ref: tuple      # joint reference, rad
    e_q: tuple        # joint error q_ref - q (waist wrapped), rad
    saturated: bool


class JointControllerCore(SampledIntegrator):
    """Sampled joint-space controller with the interface of the task-space core.

    ``output(q, qd, p_ref, v_ref, a_ref)`` then ``advance(h)``; the state is the
    integral of the joint error.
    """

    def __init__(self, config: JointControllerConfig | None = None) -> None:
        self.config = config if config is not None else JointControllerConfig()
        self.model = ArmModel(self.config.nominal)
        self.kp, self.kd, self.ki = self.config.gains()
        self.integrating = self.config.integral
        self.reset()

    def error(self, out) -> tuple:
        return out.e_q

    def reference(self, p_ref, v_ref, a_ref):
        """Joint position, velocity and acceleration of a task-space reference (raises if unreachable)."""
        m = self.model
        q1, q2, q3 = q = tuple(float(v) for v in m.inverse_kinematics(p_ref, elbow=self.config.elbow))
        S = m.shape(q1, q2, q3)
        m.check_pose(q1, q2, q3, S, self.config.singular_tol)
        return (q, *reference_rates(m, S, v_ref, a_ref))

    def evaluate(self, q, qd, p_ref, v_ref, a_ref) -> JointControlOutput:
        """The joint-space law at these inputs and the current integral state."""
        q, qd, p_ref, v_ref, a_ref = (check_inputs(n, v) for n, v in zip(INPUTS, (q, qd, p_ref, v_ref, a_ref)))
        cfg, m = self.config, self.model
        S = m.shape(*q)
        m.check_pose(*q, S, cfg.singular_tol)
        try:
            q_ref, qd_ref, qdd_ref = self.reference(p_ref, v_ref, a_ref)
        except SingularPoseError as exc:
            raise SingularPoseError(f"reference p_ref = {p_ref}: {exc}") from None
        tau, e, _ = joint_command(m, cfg.law == "pid", cfg.feedforward, cfg.integral, (self.kp, self.kd, self.ki),
                                  q, qd, S, q_ref, qd_ref, qdd_ref, self.z)
        if not all_finite(tau):
            raise FloatingPointError(f"joint control law gave non-finite torque {tau} at q = {q}")
        k = m.kinematics(S, *qd)
        return JointControlOutput(
            tau=tau, e=tuple(a - b for a, b in zip(k[:3], p_ref)), ed=tuple(a - b for a, b in zip(k[3:6], v_ref)),
            q_ref=q_ref, e_q=e, saturated=exceeds(tau, cfg.tau_max))


def reference_rates(model: ArmEquations, S, v_ref, a_ref) -> tuple:
    r"""The joint reference's velocity :math:`J^{-1} v_{ref}` and acceleration
    :math:`J^{-1} (a_{ref} - \dot J \dot q_{ref})` at the reference pose's shape ``S`` (regular)."""
    qd = model.jacobian_solve(S, *v_ref)
    jx, jy, jz = model.kinematics(S, *qd)[6:9]
    qdd = model.jacobian_solve(S, a_ref[0] - jx, a_ref[1] - jy, a_ref[2] - jz)
    return qd, qdd


def joint_command(model: ArmEquations, pid, feedforward, integral, gains, q, qd, S, q_ref, qd_ref, qdd_ref,
                  z) -> tuple:
    r"""The joint-space laws' torque: ``(tau, e, ed)`` with ``e = q_ref - q`` (the waist's wrapped),
    ``ed = qd_ref - qd``; ``pid``: :math:`\tau_i = K_{p,i} e_i + K_{d,i} \dot e_i + K_{i,i} z_i`, else
    computed torque on ``model`` at the pose's shape ``S``. ``integral`` per joint and ``feedforward``
    (computed torque's :math:`\ddot q_{ref}`) switch their terms off (Booleans, or traced)."""
    xp, joints = model.xp, range(model.n)
    kp, kd, ki = gains
    e = (wrap(xp, q_ref[0] - q[0]), *(q_ref[i] - q[i] for i in joints[1:]))      # the waist (joint 1) is cyclic
    ed = tuple(a - b for a, b in zip(qd_ref, qd))
    held = tuple(xp.where(integral[i], ki[i] * z[i], 0.0) for i in joints)

    def pid_torque():
        return tuple(kp[i] * e[i] + kd[i] * ed[i] + held[i] for i in joints)

    def computed_torque():
        acc = [xp.where(feedforward, qdd_ref[i], 0.0) + kp[i] * e[i] + kd[i] * ed[i] + held[i] for i in joints]
        return model.joint_torque(q[1], q[2], *qd, *acc, S)

    return xp.select((pid,), (pid_torque,), computed_torque), e, ed
