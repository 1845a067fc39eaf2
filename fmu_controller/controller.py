"""Task-space controller: exact linearisation (eq. 7) plus LQR-PI (eqs. 11-13) for an arm of ``n`` joints and
``m = n`` task axes (the nominal model of any arm's description: the paper's arm, a chain described as data, ...).
Holds :class:`ControllerConfig` and :class:`TaskSpaceControllerCore`, which evaluates the law of
:mod:`fmu_controller.law` (its names are re-exported here) compiled where the model says how it is traced
(:mod:`fmu_controller.law_kernel`). The law and its sign convention: ``docs/model.md``, "The task-space control
law"; what a description and a model provide: ``docs/architecture.md``, "What an arm provides".

Imports: :mod:`fmu_common`, :mod:`fmu_plant.arm` (the default arm, the input checks), :mod:`fmu_controller.law`,
:mod:`fmu_controller.law_kernel`, :mod:`fmu_controller.payload_estimator`, :mod:`fmu_controller.torque_limit`,
:mod:`fmu_controller.velocity_filter`.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np

from fmu_common.bounds import NON_NEGATIVE, POSITIVE, bounded, check_fields
from fmu_common.codegen import CompiledFunction
from fmu_common.toolchain import ProcessLocal
from fmu_common.xp import MATH
from fmu_controller.payload_estimator import (BANDWIDTH, ESTIMATE, ESTIMATE_MIN, ESTIMATION_NEEDS_ARM, ESTIMATORS,
                                              axis_bandwidth, check_estimable, estimator_settings, make_estimator)
from fmu_controller.torque_limit import limit_scale
from fmu_controller.velocity_filter import VelocityFilter
from fmu_plant.arm import (ArmEquations, ArmParams, InvalidParameterError, all_finite, check_inputs, checked_replace,
                           exceeds)

from . import law_kernel
from .law import (TASK_MODEL, AxisGains, ControlOutput, axis_design, closed_loop_poles, control_law, control_terms,
                  control_torque, integral_gain_rule, integral_rate, integrate, lqr_design, lqr_gains,
                  lqr_gains_riccati)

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
    "INPUTS",
    "check_controller_inputs",
    "ESTIMATION_NEEDS_ARM",
]


def nominal_model(nominal):
    """The law's nominal model of the arm's description ``nominal``: its ``model()``
    (:class:`~fmu_plant.arm.ArmModel` of an :class:`~fmu_plant.arm.ArmParams`, :class:`~fmu_plant.chain.ChainModel`
    of a :class:`~fmu_plant.chain.ChainDescription`)."""
    return nominal.model()


def _sizes(nominal) -> tuple[int, int]:
    """``(n, m)`` of a nominal model's description (checked: an arm's description, which makes its ``model()``)."""
    if not callable(getattr(nominal, "model", None)):
        raise InvalidParameterError(f"nominal must be ArmParams or a ChainDescription, got {type(nominal).__name__}")
    return nominal.n, nominal.m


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
        The controller's model of the arm (knows nothing of the payload), any arm's description (its ``model()``);
        it sets ``n`` and ``m``.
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
    dx_max: tuple = bounded(0.01, bounds=POSITIVE, size=ArmEquations.m)
    dv_max: tuple = bounded(math.inf, bounds=POSITIVE, size=ArmEquations.m, allow_inf=True)
    u_max: tuple = bounded(1.0, bounds=POSITIVE, size=ArmEquations.m)
    zeta_min: float = bounded(0.0, bounds=NON_NEGATIVE)
    integral: tuple = False
    K_I: tuple = None
    feedforward: bool = True
    tau_max: tuple = bounded(None, bounds=POSITIVE, size=ArmEquations.n, optional=True)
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
            s(self, "tau_max", tuple(self.nominal.tau_max))
        s(self, "integral", _per_axis("integral", self.integral, m, bool))
        s(self, "K_I", _per_axis("K_I", self.K_I, m))
        if not isinstance(self.feedforward, (bool, np.bool_)):
            raise InvalidParameterError(f"feedforward must be a Boolean, got {self.feedforward!r}")
        self.gains()  # validates the integral gains
        if not isinstance(self.payload_estimation, (bool, np.bool_)):
            raise InvalidParameterError(f"payload_estimation must be a Boolean, got {self.payload_estimation!r}")
        if self.payload_estimation:
            check_estimable(self.nominal)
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
    velocities in, ``n`` torques out, ``m`` task axes of reference, error and integral. With a nominal model that
    says how it is traced (its ``kernels``: the plain :class:`~fmu_plant.arm.ArmModel`, a
    :class:`~fmu_plant.chain.ChainModel`), :meth:`evaluate` calls the compiled arithmetic of the law
    (:attr:`kernel`, generated from :func:`control_terms` and :func:`control_torque` by
    :func:`fmu_controller.law_kernel.compiled_law`, its coefficients the model's ``law_args``; None where it is
    not available), whose result is Python's to the bit; where it refuses an input or a value is not finite,
    Python decides.
    """

    # the compiled law, the function that calls it or Python, and how its pose is read (_load_kernels)
    PROCESS_LOCAL = ("_kernel", "_law", "_unflat_pose")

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
        """:attr:`kernel`: the compiled law of this controller's ``feedforward``, if its model says how it is traced
        (``kernels``) and the law is available (None: the Python path), and :attr:`model_args`, the nominal
        model's coefficients as the law takes them (its ``law_args``; none without a compiled law)."""
        m = self.model
        traced = getattr(m, "kernels", None)
        if traced is not None:
            self.kernel = law_kernel.compiled_law(self.config.feedforward, traced).function
            self.model_args = m.law_args
        else:
            self.kernel, self.model_args = None, ()
        # the compiled law returns its pose flattened where the model's pose is nested (None: as it is)
        self._unflat_pose = getattr(traced, "unflat_pose", None)

    kernel = CompiledFunction("_law", "_python_output", "_compiled_output",
                              doc="The compiled law (None: the Python law); setting it sets the law :meth:`evaluate` "
                                  "calls.")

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
        # the compiled law, or the Python law where there is none or it refused (its result or its error)
        out = self._law(q, qd, p_ref, v_ref, a_ref, self.z, self.gain_values, *self.model_args)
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

    def _python_output(self, q, qd, p_ref, v_ref, a_ref, z, *coefficients) -> ControlOutput:
        """:func:`control_law` in Python (inputs checked) of the compiled law's arguments (the gains and the
        nominal model's ``coefficients`` are this core's own)."""
        cfg = self.config
        check_controller_inputs(q, qd, p_ref, v_ref, a_ref)
        return control_law(self.model, self.gains, cfg.feedforward, cfg.singular_tol, cfg.tau_max,
                           q, qd, p_ref, v_ref, a_ref, z)

    def _compiled_output(self, terms, args) -> ControlOutput:
        """:func:`control_law`'s output of the compiled law's ``terms`` of its arguments ``args`` (``q`` first)."""
        m, q = self.model, args[0]
        P, e, ed, u, tau = terms
        cfg = self.config
        if self._unflat_pose is not None:       # e.g. a chain's (u, o) of pairs, flattened
            P = self._unflat_pose(P)
        singular = m.check_task_pose(q, P, cfg.singular_tol)    # as control_law's, on the same pose
        return ControlOutput(tau, e, ed, u, exceeds(tau, cfg.tau_max), singular=singular)
