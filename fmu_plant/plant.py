"""The arm plant: saturated actuators and a fixed-step integrator around :mod:`fmu_plant.arm`.

The plant holds the torque constant over a communication step (zero-order
hold), saturates it at ``+-tau_max`` and integrates the rigid-body dynamics
with a fixed number of classical Runge-Kutta (RK4) sub-steps, or, as a
tight-tolerance reference, with :func:`scipy.integrate.solve_ivp`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from fmu_common.bounds import Bounds
from fmu_common.codegen import call_compiled
from fmu_common.toolchain import ProcessLocal

from .arm import MATH, ArmModel, ArmParams, InvalidInputError, InvalidParameterError, all_finite, check_inputs
from .sensor import SensorModel

__all__ = ["ArmPlantCore", "ForwardDynamics", "capture", "rk4_step", "rk4_substep", "rk4_sizes", "ivp_step",
           "INTEGRATORS", "InvalidInputError"]

INTEGRATORS = ("rk4", "solve_ivp")
MAX_SUBSTEPS = 1000
SUBSTEPS = Bounds(integer=True, min=1, max=MAX_SUBSTEPS)     # RK4 sub-steps per communication step


class ForwardDynamics(Protocol):
    """What :func:`rk4_step` integrates: :class:`~fmu_plant.arm.ArmModel`, :class:`~fmu_plant.arm.ArmBatch`
    or :class:`~fmu_plant.pinocchio_arm.PinocchioArm`."""

    def joint_acceleration(self, q1, q2, q3, w1, w2, w3, t1, t2, t3, S=None) -> tuple:
        """Joint accelerations at joint angles ``q``, velocities ``w`` and torques ``t``
        (``S``: the pose's ``ArmEquations.shape`` if the caller has it; it may be ignored)."""


def rk4_sizes(dt: float, substeps: int) -> tuple:
    r"""The sub-step length :math:`h = dt / substeps` and its fractions :math:`(h, \tfrac h2, \tfrac h6)`."""
    h = dt / substeps
    return h, 0.5 * h, h / 6.0


def rk4_substep(fd, x: tuple, tau: tuple, h: float, h2: float, h6: float, S=None) -> tuple:
    r"""One classical Runge-Kutta sub-step of length ``h`` (``h2``, ``h6``: :func:`rk4_sizes`).

    With :math:`f` the forward dynamics ``fd`` (a ``joint_acceleration``) at the constant torque ``tau``,
    :math:`k_1 = f(x)`, :math:`k_2 = f(x + \tfrac h2 k_1)`, :math:`k_3 = f(x + \tfrac h2 k_2)`,
    :math:`k_4 = f(x + h k_3)`, :math:`x \leftarrow x + \tfrac h6 (k_1 + 2 k_2 + 2 k_3 + k_4)`.
    Only arithmetic is used here: the entries may be floats, arrays or the tracer values
    from which :mod:`fmu_plant.kernel` generates the compiled step.
    """
    q1, q2, q3, w1, w2, w3 = x
    t1, t2, t3 = tau
    # stage velocities (w, b, d, f) and accelerations (a, c, e, g)
    a1, a2, a3 = fd(q1, q2, q3, w1, w2, w3, t1, t2, t3, S)
    b1, b2, b3 = w1 + h2 * a1, w2 + h2 * a2, w3 + h2 * a3
    c1, c2, c3 = fd(q1 + h2 * w1, q2 + h2 * w2, q3 + h2 * w3, b1, b2, b3, t1, t2, t3)
    d1, d2, d3 = w1 + h2 * c1, w2 + h2 * c2, w3 + h2 * c3
    e1, e2, e3 = fd(q1 + h2 * b1, q2 + h2 * b2, q3 + h2 * b3, d1, d2, d3, t1, t2, t3)
    f1, f2, f3 = w1 + h * e1, w2 + h * e2, w3 + h * e3
    g1, g2, g3 = fd(q1 + h * d1, q2 + h * d2, q3 + h * d3, f1, f2, f3, t1, t2, t3)
    return (q1 + h6 * (w1 + 2.0 * (b1 + d1) + f1),
            q2 + h6 * (w2 + 2.0 * (b2 + d2) + f2),
            q3 + h6 * (w3 + 2.0 * (b3 + d3) + f3),
            w1 + h6 * (a1 + 2.0 * (c1 + e1) + g1),
            w2 + h6 * (a2 + 2.0 * (c2 + e2) + g2),
            w3 + h6 * (a3 + 2.0 * (c3 + e3) + g3))


def rk4_step(model: ForwardDynamics, x: tuple, tau: tuple, dt: float, substeps: int = 1, S=None) -> tuple:
    r"""Advance ``x = (q1, q2, q3, qd1, qd2, qd3)`` by ``dt`` with constant ``tau``.

    Classical fourth-order Runge-Kutta, ``substeps`` equal sub-steps (:func:`rk4_substep`)
    of length :math:`h = dt / substeps`. The state entries may be floats (one case) or
    arrays (a batch, with ``model`` an :class:`~fmu_plant.arm.ArmBatch`). ``S``: the
    model's shape of ``x``, if the caller has it (it serves the first stage).
    """
    fd = model.joint_acceleration
    h, h2, h6 = rk4_sizes(dt, substeps)
    for _ in range(substeps):
        x = rk4_substep(fd, x, tau, h, h2, h6, S)
        S = None
    return x


def ivp_step(model: ForwardDynamics, x: tuple, tau: tuple, dt: float,
             rtol: float = 1e-11, atol: float = 1e-12) -> tuple:
    """Advance ``x`` by ``dt`` with constant ``tau`` using an adaptive DOP853 solver."""
    # imported here, not at module level: the FMUs bundle this module, and a host that
    # embeds Python (ecos) crashed at exit once scipy.integrate had been loaded into it
    from scipy.integrate import solve_ivp

    t1, t2, t3 = tau

    def rhs(_t, s):
        return (s[3], s[4], s[5]) + model.joint_acceleration(s[0], s[1], s[2], s[3], s[4], s[5], t1, t2, t3)

    sol = solve_ivp(rhs, (0.0, dt), np.asarray(x, dtype=float), method="DOP853",
                    rtol=rtol, atol=atol)
    if not sol.success:  # pragma: no cover - DOP853 on a smooth ODE
        raise RuntimeError(f"solve_ivp failed over a step of {dt:.6g} s: {sol.message}")
    return tuple(float(v) for v in sol.y[:, -1])


@dataclass
class PlantOutputs:
    q: tuple
    qd: tuple
    p: tuple
    v: tuple


def capture(empty, loaded, x, closed, command, xp=MATH) -> tuple:
    r"""The state ``(x, closed)`` after the gripper command ``command`` at the state ``x`` (6 floats) with the
    gripper ``closed`` (1.0) or open (0.0), for the arm without (``empty``) and with (``loaded``) its payload.

    Closing (``command >= 0.5`` while open) on a payload at rest is a perfectly inelastic capture: the
    generalised momentum is conserved, :math:`\dot q^+ = M_{loaded}^{-1} M_{empty} \dot q^-`; opening leaves
    the velocities as they are. Straight-line arithmetic over ``xp`` (the tracer generates the C plant's)."""
    closing = (command >= 0.5) & (closed < 0.5)
    q2, q3, w1, w2, w3 = x[1], x[2], x[3], x[4], x[5]
    e11, e22, e23, e33 = empty.dynamics_terms(q2, q3, 0.0, 0.0, 0.0)[:4]
    l11, l22, l23, l33 = loaded.dynamics_terms(q2, q3, 0.0, 0.0, 0.0)[:4]
    p1, p2, p3 = e11 * w1, e22 * w2 + e23 * w3, e23 * w2 + e33 * w3     # momentum before, M_empty qd
    det = l22 * l33 - l23 * l23
    v = (p1 / l11, (l33 * p2 - l23 * p3) / det, (l22 * p3 - l23 * p2) / det)
    where = xp.where
    return (*x[:3], *(where(closing, a, b) for a, b in zip(v, x[3:]))), where(command >= 0.5, 1.0, 0.0)


class ArmPlantCore(ProcessLocal):
    """The plant as a stateful unit: ``reset``, ``outputs`` (``tip``), ``step``.

    Parameters
    ----------
    params : ArmParams
        The true arm, payload included.
    q0, qd0 : 3 floats
        Initial joint angles (rad) and velocities (rad/s).
    integrator : {"rk4", "solve_ivp"}
    substeps : int
        RK4 sub-steps per communication step.
    dynamics : ForwardDynamics or None
        The forward dynamics integrated (None: the :class:`~fmu_plant.arm.ArmModel` of ``params``).
    sensor : SensorModel or None
        The measurement of the joint angles and velocities (:meth:`measured`; None: the state itself).

    With RK4 and the plain ``ArmModel``, :meth:`step` calls the compiled RK4 step
    (:attr:`kernel`, generated from :func:`rk4_substep` and the model's equations by
    :mod:`fmu_plant.kernel`; None where it is not available), whose result is that of
    :func:`rk4_step` to the bit. :meth:`tip` calls the compiled tip kinematics of ``ArmModel``
    (:attr:`tip_kernel`, generated from :meth:`~fmu_plant.arm.ArmEquations.tip`; None where it is
    not available), whose result is Python's to the bit.
    """

    PROCESS_LOCAL = ("kernel", "tip_kernel")      # the compiled functions (ProcessLocal)

    def __init__(self, params: ArmParams | None = None, q0=(0.0, 0.0, 0.0), qd0=(0.0, 0.0, 0.0),
                 integrator: str = "rk4", substeps: int = 1, dynamics=None, sensor: SensorModel | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise InvalidParameterError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        substeps = SUBSTEPS.check("substeps", substeps)
        self.model = ArmModel(params)
        # the forward dynamics integrated (ForwardDynamics); the kinematics of the outputs stay ArmModel's
        self.dynamics = self.model if dynamics is None else dynamics
        self.integrator = integrator
        self.substeps = int(substeps)
        self.sensor = sensor if sensor is not None and sensor.active else None
        # the gripper: the payload of ``params`` is attached while it is closed (grip >= 0.5); open, the arm
        # carries nothing (the same arm without m_load)
        self.empty = ArmModel(replace(self.model.params, m_load=0.0))
        self.custom = dynamics is not None
        self._load_kernels()
        self.q0 = check_inputs("q0", q0)
        self.qd0 = check_inputs("qd0", qd0)
        self.reset()

    def _load_kernels(self) -> None:
        """The compiled RK4 step of ArmModel's dynamics and its tip kinematics, each if it applies and is
        available (None: the Python path)."""
        from .kernel import compiled_step, compiled_tip   # here: the kernel module is generated from this one

        plain = self.integrator == "rk4" and type(self.dynamics) is ArmModel
        self.kernel = compiled_step().function if plain else None
        self.tip_kernel = compiled_tip().function         # self.model is always an ArmModel

    def reset(self) -> None:
        self.x = self.q0 + self.qd0
        self.closed = 1.0                # the gripper holds the payload (1.0) or not (0.0)

    def grip(self, command: float) -> None:
        r"""Close (``command >= 0.5``) or open the gripper at the current state.

        Closing on a payload at rest is a perfectly inelastic capture: the generalised momentum of the arm
        and the resting payload is conserved, :math:`\dot q^+ = M_{loaded}^{-1} M_{empty} \dot q^-`; opening
        leaves the velocities as they are (the payload leaves with the tip's velocity). Straight-line
        arithmetic: the new velocities and the gripper state are selected with ``where``."""
        if not all_finite((command,)):
            check_inputs("grip", (command,))
        self.x, self.closed = capture(self.empty, self.model, self.x, self.closed, command)

    def tip(self) -> tuple:
        """Tip position and velocity ``((x, y, z), (vx, vy, vz))`` of the current state
        (:meth:`~fmu_plant.arm.ArmEquations.tip` of :attr:`model`)."""
        x = self.x
        pv = call_compiled(self.tip_kernel, x, self.model.geometry)
        # the Python path where the kernel refused or a value is not finite: it decides
        return pv if pv is not None else self.model.tip(*x)

    def measured(self, step: int) -> tuple:
        """The measured ``(q, qd)`` (6 values) of the current state at communication point ``step``
        (the state itself without a sensor model: :mod:`fmu_plant.sensor`)."""
        return self.x if self.sensor is None else self.sensor.measure(self.x, step)

    def outputs(self) -> PlantOutputs:
        x = self.x
        p, v = self.tip()
        return PlantOutputs(q=x[:3], qd=x[3:], p=p, v=v)

    def applied_torque(self, tau) -> tuple:
        """The torque the actuators deliver for command ``tau`` (checked, saturated)."""
        if not all_finite(tau):
            check_inputs("tau", tau)              # raises, naming the entry
        return self.model.saturate(tau)

    def step(self, tau, dt: float) -> None:
        """Hold ``tau`` (saturated) for ``dt`` seconds and integrate."""
        if not 0.0 < dt < math.inf:               # also NaN
            raise InvalidParameterError(f"step size must be > 0 and finite, got {dt!r}")
        t = self.applied_torque(tau)
        if self.closed < 0.5 and self.custom:
            raise InvalidInputError("grip = 0 (open) needs the plant's own dynamics: this plant integrates "
                                    "another model of the loaded arm")
        closed = self.closed >= 0.5
        if self.kernel is not None:
            # the coefficients of the arm with or without the payload (the gripper's state)
            d = self.dynamics
            inertial = tuple(MATH.where(closed, a, b) for a, b in zip(d.inertial, self.empty.inertial))
            x = call_compiled(self.kernel, self.x, t, dt, self.substeps, inertial, d.friction)
            if x is not None and all_finite(x):
                self.x = x
                return
        # the Python path; after the kernel, it decides where the kernel refused or diverged (where
        # Python raises, e.g. math.sin(inf), the C result is not finite): its result or its error
        model = self.dynamics if closed else self.empty
        if self.integrator == "rk4":
            x = rk4_step(model, self.x, t, dt, self.substeps)
        else:
            x = ivp_step(model, self.x, t, dt)
        if not all_finite(x):
            raise FloatingPointError(f"plant state diverged to {x} under tau = {t}")
        self.x = x
