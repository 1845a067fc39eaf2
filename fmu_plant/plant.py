"""The plant of an arm of ``n`` joints: saturated actuators, a gripper and a fixed-step integrator around the
arm's model (:mod:`fmu_plant.arm`'s 3-joint arm or a chain described as data, :mod:`fmu_plant.chain`).

The plant holds the torque constant over a communication step (zero-order hold), saturates it at ``+-tau_max``
and integrates the rigid-body dynamics with a fixed number of classical Runge-Kutta (RK4) sub-steps, or, as a
tight-tolerance reference, with :func:`scipy.integrate.solve_ivp`. Sizes come from the model (``n``, ``m``).
Imports :mod:`fmu_common`, numpy and the plant's model modules.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fmu_common.bounds import Bounds
from fmu_common.codegen import call_compiled
from fmu_common.toolchain import ProcessLocal

from .arm import MATH, ArmBatch, ArmModel, ArmParams, InvalidInputError, InvalidParameterError, all_finite, check_inputs
from .chain import ChainBatch, ChainDescription, ChainModel
from .sensor import SensorModel

__all__ = ["ArmPlantCore", "ForwardDynamics", "batch_model", "capture", "plant_model", "rk4_step", "rk4_substep",
           "rk4_sizes", "ivp_step", "INTEGRATORS", "InvalidInputError"]

INTEGRATORS = ("rk4", "solve_ivp")
MAX_SUBSTEPS = 1000
SUBSTEPS = Bounds(integer=True, min=1, max=MAX_SUBSTEPS)     # RK4 sub-steps per communication step


class ForwardDynamics(Protocol):
    """What :func:`rk4_step` integrates: a model of ``n`` joints and ``m`` task coordinates
    (:class:`~fmu_plant.arm.ArmModel`, :class:`~fmu_plant.arm.ArmBatch`,
    :class:`~fmu_plant.pinocchio_arm.PinocchioArm`, :class:`~fmu_plant.chain.ChainModel`,
    :class:`~fmu_plant.chain.ChainBatch`)."""

    n: int          # joints: the state is (q_1 .. q_n, qd_1 .. qd_n)
    m: int          # task coordinates of the tip

    def joint_acceleration(self, *x) -> tuple:
        """Joint accelerations (``n``) at the ``3 n`` scalars ``q_1 .. q_n, qd_1 .. qd_n, tau_1 .. tau_n``; a model
        may take the pose ``S`` after them (its ``pose``: ``ArmEquations.shape``, ``ChainEquations.frames``;
        :func:`rk4_substep` passes it only if the caller has it)."""


def rk4_sizes(dt: float, substeps: int) -> tuple:
    r"""The sub-step length :math:`h = dt / substeps` and its fractions :math:`(h, \tfrac h2, \tfrac h6)`."""
    h = dt / substeps
    return h, 0.5 * h, h / 6.0


def rk4_substep(fd, x: tuple, tau: tuple, h: float, h2: float, h6: float, S=None) -> tuple:
    r"""One classical Runge-Kutta sub-step of length ``h`` (``h2``, ``h6``: :func:`rk4_sizes`) of ``n = len(tau)``
    joints, ``x = (q_1 .. q_n, qd_1 .. qd_n)``.

    With :math:`f` the forward dynamics ``fd`` (a ``joint_acceleration``) at the constant torque ``tau``,
    :math:`k_1 = f(x)`, :math:`k_2 = f(x + \tfrac h2 k_1)`, :math:`k_3 = f(x + \tfrac h2 k_2)`,
    :math:`k_4 = f(x + h k_3)`, :math:`x \leftarrow x + \tfrac h6 (k_1 + 2 k_2 + 2 k_3 + k_4)`, entry by entry in
    this order (the same floating-point operations for any ``n``). Only arithmetic is used here: the entries may
    be floats, arrays or the tracer values from which :mod:`fmu_plant.kernel` generates the compiled step.
    """
    n = len(tau)
    q, w = x[:n], x[n:]
    # stage velocities (w, b, d, f) and accelerations (a, c, e, g)
    a = fd(*q, *w, *tau) if S is None else fd(*q, *w, *tau, S)
    b = tuple(wi + h2 * ai for wi, ai in zip(w, a))
    c = fd(*(qi + h2 * wi for qi, wi in zip(q, w)), *b, *tau)
    d = tuple(wi + h2 * ci for wi, ci in zip(w, c))
    e = fd(*(qi + h2 * bi for qi, bi in zip(q, b)), *d, *tau)
    f = tuple(wi + h * ei for wi, ei in zip(w, e))
    g = fd(*(qi + h * di for qi, di in zip(q, d)), *f, *tau)
    return (*(qi + h6 * (wi + 2.0 * (bi + di) + fi) for qi, wi, bi, di, fi in zip(q, w, b, d, f)),
            *(wi + h6 * (ai + 2.0 * (ci + ei) + gi) for wi, ai, ci, ei, gi in zip(w, a, c, e, g)))


def rk4_step(model: ForwardDynamics, x: tuple, tau: tuple, dt: float, substeps: int = 1, S=None) -> tuple:
    r"""Advance ``x = (q_1 .. q_n, qd_1 .. qd_n)`` by ``dt`` with constant ``tau`` (``n`` torques).

    Classical fourth-order Runge-Kutta, ``substeps`` equal sub-steps (:func:`rk4_substep`)
    of length :math:`h = dt / substeps`. The state entries may be floats (one case) or
    arrays (a batch, with ``model`` an :class:`~fmu_plant.arm.ArmBatch` or a
    :class:`~fmu_plant.chain.ChainBatch`). ``S``: the model's pose of ``x`` (``model.pose``), if the
    caller has it (it serves the first stage).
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

    n = len(tau)

    def rhs(_t, s):
        return (*s[n:], *model.joint_acceleration(*s, *tau))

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
    r"""The state ``(x, closed)`` after the gripper command ``command`` at the state ``x`` (``2 n`` floats) with the
    gripper ``closed`` (1.0) or open (0.0), for the arm without (``empty``) and with (``loaded``) its payload.

    Closing (``command >= 0.5`` while open) on a payload at rest is a perfectly inelastic capture: the
    generalised momentum is conserved, :math:`\dot q^+ = M_{loaded}^{-1} M_{empty} \dot q^-` (the model's own
    solve, ``loaded.capture_velocities``: the 3-joint arm's closed form, the chain's LDL^T); opening leaves
    the velocities as they are. Straight-line arithmetic over ``xp`` (the tracer generates the C plant's)."""
    closing = (command >= 0.5) & (closed < 0.5)
    n = len(x) // 2
    v = loaded.capture_velocities(empty, x[:n], x[n:])
    where = xp.where
    return (*x[:n], *(where(closing, a, b) for a, b in zip(v, x[n:]))), where(command >= 0.5, 1.0, 0.0)


def plant_model(params=None):
    """The model of a plant's arm: :class:`~fmu_plant.arm.ArmModel` of an :class:`~fmu_plant.arm.ArmParams`
    (None: the default arm), :class:`~fmu_plant.chain.ChainModel` of a :class:`~fmu_plant.chain.ChainDescription`."""
    if isinstance(params, ChainDescription):
        return ChainModel(params)
    if params is None or isinstance(params, ArmParams):
        return ArmModel(params)
    raise InvalidParameterError(f"a plant's arm is an ArmParams or a ChainDescription, got {type(params).__name__}")


def batch_model(params):
    """The model of ``N`` arms at once, one entry per case: :class:`~fmu_plant.arm.ArmBatch` of a sequence of
    :class:`~fmu_plant.arm.ArmParams`, :class:`~fmu_plant.chain.ChainBatch` of one of
    :class:`~fmu_plant.chain.ChainDescription` (of one number of joints). Raises
    :class:`~fmu_plant.arm.InvalidParameterError` for an empty sequence or one that mixes the kinds."""
    params = tuple(params)
    if not params:
        raise InvalidParameterError("a batch needs at least one arm")
    for kind, batch in ((ArmParams, ArmBatch), (ChainDescription, ChainBatch)):
        if isinstance(params[0], kind):
            for i, p in enumerate(params):
                if not isinstance(p, kind):
                    raise InvalidParameterError(f"a batch is of one kind of arm: case 0 is {kind.__name__}, "
                                                f"case {i} is {type(p).__name__}")
            return batch(params)
    raise InvalidParameterError(f"a batch's arm is an ArmParams or a ChainDescription, got "
                                f"{type(params[0]).__name__}")


class ArmPlantCore(ProcessLocal):
    """The plant as a stateful unit: ``reset``, ``outputs`` (``tip``), ``step``.

    Sized by its model (:func:`plant_model`): ``n`` joints, ``m`` task coordinates of the tip.

    Parameters
    ----------
    params : ArmParams or ChainDescription or None
        The true arm, payload included (None: the default ``ArmParams``).
    q0, qd0 : n floats or None
        Initial joint angles (rad) and velocities (rad/s); None: zeros.
    integrator : {"rk4", "solve_ivp"}
    substeps : int
        RK4 sub-steps per communication step.
    dynamics : ForwardDynamics or None
        The forward dynamics integrated (None: the :class:`~fmu_plant.arm.ArmModel` of ``params``).
    sensor : SensorModel or None
        The measurement of the joint angles and velocities (:meth:`measured`; None: the state itself).

    With RK4 and the model's own dynamics, :meth:`step` calls the compiled RK4 step
    (:attr:`kernel`, generated from :func:`rk4_substep` and the model's equations by
    :mod:`fmu_plant.kernel` or :mod:`fmu_plant.chain_kernel`; None where it is not available), whose result is
    that of :func:`rk4_step` to the bit. :meth:`tip` calls the compiled tip kinematics of the model
    (:attr:`tip_kernel`, generated from its ``tip``; None where it is not available), whose result is Python's
    to the bit.
    """

    PROCESS_LOCAL = ("kernel", "tip_kernel")      # the compiled functions (ProcessLocal)

    def __init__(self, params=None, q0=None, qd0=None, integrator: str = "rk4", substeps: int = 1, dynamics=None,
                 sensor: SensorModel | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise InvalidParameterError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        substeps = SUBSTEPS.check("substeps", substeps)
        self.model = plant_model(params)
        self.n, self.m = self.model.n, self.model.m
        # the forward dynamics integrated (ForwardDynamics); the kinematics of the outputs stay ArmModel's
        self.dynamics = self.model if dynamics is None else dynamics
        self.integrator = integrator
        self.substeps = int(substeps)
        self.sensor = sensor if sensor is not None and sensor.active else None
        # the gripper: the payload of ``params`` is attached while it is closed (grip >= 0.5); open, the arm
        # carries nothing (the same arm without m_load)
        self.empty = self.model.without_payload()
        self.custom = dynamics is not None
        self._load_kernels()
        self.q0 = self._joint_vector("q0", q0)
        self.qd0 = self._joint_vector("qd0", qd0)
        self.reset()

    def _joint_vector(self, name: str, values) -> tuple:
        """``values`` (None: zeros) as ``n`` finite floats, or :class:`InvalidParameterError` naming ``name``."""
        if values is None:
            return (0.0,) * self.n
        out = check_inputs(name, values)
        if len(out) != self.n:
            raise InvalidParameterError(f"{name} must be {self.n} values (one per joint), got {len(out)}")
        return out

    def _load_kernels(self) -> None:
        """The compiled RK4 step of ArmModel's dynamics and its tip kinematics, each if it applies and is
        available (None: the Python path)."""
        # imported here: the kernel modules are generated from this one
        if type(self.model) is ChainModel:             # the chain's, sized by n; its coefficients an array
            from .chain_kernel import compiled_step, compiled_tip

            plain = self.integrator == "rk4" and self.dynamics is self.model
            self.kernel = compiled_step(self.n).function if plain else None
            self.tip_kernel = compiled_tip(self.n).function
            return
        from .kernel import compiled_step, compiled_tip

        plain = self.integrator == "rk4" and type(self.dynamics) is ArmModel
        self.kernel = compiled_step().function if plain else None
        self.tip_kernel = compiled_tip().function if type(self.model) is ArmModel else None

    def _step_args(self, closed: bool) -> tuple:
        """The compiled step's coefficient arguments for the arm with (``closed``) or without its payload."""
        if type(self.model) is ChainModel:
            return (self.model if closed else self.empty).kernel_args
        # the coefficients of the arm with or without the payload (the gripper's state)
        d = self.dynamics
        return tuple(d.inertial if closed else self.empty.inertial), d.friction

    def reset(self) -> None:
        self.x = self.q0 + self.qd0
        self.closed = 1.0                # the gripper holds the payload (1.0) or not (0.0)

    def grip(self, command: float) -> None:
        r"""Close (``command >= 0.5``) or open the gripper at the current state.

        Closing on a payload at rest is a perfectly inelastic capture: the generalised momentum of the arm
        and the resting payload is conserved, :math:`\dot q^+ = M_{loaded}^{-1} M_{empty} \dot q^-`; opening
        leaves the velocities as they are (the payload leaves with the tip's velocity). :func:`capture` (straight-line
        arithmetic, the C plant's) runs where the gripper closes; elsewhere it would select the state as it is and
        only the gripper's state changes, which is set here (the same values, without two mass matrices a step)."""
        if not all_finite((command,)):
            check_inputs("grip", (command,))
        if command >= 0.5 and self.closed < 0.5:
            self.x, self.closed = capture(self.empty, self.model, self.x, self.closed, command)
        else:
            self.closed = 1.0 if command >= 0.5 else 0.0

    def tip(self) -> tuple:
        """Tip position and velocity (``m`` each: ``((x, y, z), (vx, vy, vz))`` for the 3-joint arm) of the current
        state (:meth:`~fmu_plant.arm.ArmEquations.tip` of :attr:`model`)."""
        x = self.x
        if self.tip_kernel is None:
            return self.model.tip(*x)
        pv = call_compiled(self.tip_kernel, x, *self.model.tip_args)
        # the Python path where the kernel refused or a value is not finite: it decides
        return pv if pv is not None else self.model.tip(*x)

    def measured(self, step: int) -> tuple:
        """The measured ``(q, qd)`` (``2 n`` values) of the current state at communication point ``step``
        (the state itself without a sensor model: :mod:`fmu_plant.sensor`)."""
        return self.x if self.sensor is None else self.sensor.measure(self.x, step)

    def outputs(self) -> PlantOutputs:
        x = self.x
        p, v = self.tip()
        n = self.n
        return PlantOutputs(q=x[:n], qd=x[n:], p=p, v=v)

    def applied_torque(self, tau) -> tuple:
        """The torque the actuators deliver for command ``tau`` (checked, saturated)."""
        if len(tau) != self.n:
            raise InvalidInputError(f"tau must be {self.n} values (one per joint), got {len(tau)}")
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
            x = call_compiled(self.kernel, self.x, t, dt, self.substeps, *self._step_args(closed))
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
