"""The plant of an arm of ``n`` joints: saturated actuators, a gripper and a fixed-step integrator around the
model of any arm's description (its ``model()``: the paper's 3-joint arm, a chain described as data, ...), with the
compiled step and tip where the model says how they are traced (its ``kernels``). Sizes come from the model
(``n``, ``m``). What a description and a model provide: ``docs/architecture.md``, "What an arm provides".

Imports: :mod:`fmu_common`, :mod:`fmu_plant.arm` (the default arm, the input checks), the step equations
(:mod:`fmu_plant.integration`) and the compiled functions of any model (:mod:`fmu_plant.kernel`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fmu_common.codegen import CompiledFunction
from fmu_common.toolchain import ProcessLocal

from . import kernel
from .arm import ArmParams, InvalidInputError, InvalidParameterError, all_finite, check_inputs
from .integration import (INTEGRATORS, MAX_SUBSTEPS, SUBSTEPS, ForwardDynamics, capture, ivp_step, rk4_sizes, rk4_step,
                          rk4_substep)
from .sensor import SensorModel

__all__ = ["ArmPlantCore", "PlantOutputs", "plant_model", "batch_model", "InvalidInputError",
           # the step equations, defined in fmu_plant.integration
           "ForwardDynamics", "capture", "rk4_step", "rk4_substep", "rk4_sizes", "ivp_step", "INTEGRATORS",
           "MAX_SUBSTEPS", "SUBSTEPS"]


@dataclass
class PlantOutputs:
    q: tuple
    qd: tuple
    p: tuple
    v: tuple


def _is_description(params) -> bool:
    """Whether ``params`` is an arm's description: it makes its model (``model()``) and its batch's
    (``batch_model``)."""
    return callable(getattr(params, "model", None)) and callable(getattr(params, "batch_model", None))


def plant_model(params=None):
    """The model of a plant's arm: the ``model()`` of its description ``params`` (None: the default
    :class:`~fmu_plant.arm.ArmParams`; :class:`~fmu_plant.arm.ArmModel` of an ``ArmParams``,
    :class:`~fmu_plant.chain.ChainModel` of a :class:`~fmu_plant.chain.ChainDescription`)."""
    params = ArmParams() if params is None else params
    if not _is_description(params):
        raise InvalidParameterError(f"a plant's arm is an ArmParams or a ChainDescription, got {type(params).__name__}")
    return params.model()


def batch_model(params):
    """The model of ``N`` arms at once, one entry per case: the ``batch_model`` of their descriptions' kind
    (:class:`~fmu_plant.arm.ArmBatch` of a sequence of :class:`~fmu_plant.arm.ArmParams`,
    :class:`~fmu_plant.chain.ChainBatch` of one of :class:`~fmu_plant.chain.ChainDescription` of one number of
    joints). Raises :class:`~fmu_plant.arm.InvalidParameterError` for an empty sequence or one that mixes the
    kinds."""
    params = tuple(params)
    if not params:
        raise InvalidParameterError("a batch needs at least one arm")
    first = params[0]
    if not _is_description(first):
        raise InvalidParameterError(f"a batch's arm is an ArmParams or a ChainDescription, got "
                                    f"{type(first).__name__}")
    for i, p in enumerate(params):
        if not isinstance(p, type(first)):
            raise InvalidParameterError(f"a batch is of one kind of arm: case 0 is {type(first).__name__}, "
                                        f"case {i} is {type(p).__name__}")
    return first.batch_model(params)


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
        The forward dynamics integrated (None: the model of ``params``).
    sensor : SensorModel or None
        The measurement of the joint angles and velocities (:meth:`measured`; None: the state itself).

    With RK4 and dynamics that say how they are traced (their ``kernels``: the model's own, or another model of
    that kind), :meth:`step` calls the compiled RK4 step (:attr:`kernel`, generated from :func:`rk4_substep` and
    the dynamics' equations by :func:`fmu_plant.kernel.compiled_step`, its coefficients their ``step_args``; None
    where it is not available), whose result is that of :func:`rk4_step` to the bit. :meth:`tip` calls the
    compiled tip kinematics of the model (:attr:`tip_kernel`, generated from its ``tip``, its coefficients its
    ``tip_args``; None where it is not available), whose result is Python's to the bit.
    """

    # the compiled functions and the functions that call them or Python (ProcessLocal)
    PROCESS_LOCAL = ("_kernel", "_step", "_tip_kernel", "_tip")

    def __init__(self, params=None, q0=None, qd0=None, integrator: str = "rk4", substeps: int = 1, dynamics=None,
                 sensor: SensorModel | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise InvalidParameterError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        substeps = SUBSTEPS.check("substeps", substeps)
        self.model = plant_model(params)
        self.n, self.m = self.model.n, self.model.m
        # the forward dynamics integrated (ForwardDynamics); the kinematics of the outputs stay the model's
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
        """The compiled RK4 step of the dynamics and the compiled tip kinematics of the model, each if the model
        says how it is traced (``kernels``; for the step, with RK4) and it is available (None: the Python path)."""
        traced = getattr(self.dynamics, "kernels", None) if self.integrator == "rk4" else None
        self.kernel = kernel.compiled_step(traced).function if traced is not None else None
        traced = getattr(self.model, "kernels", None)
        self.tip_kernel = kernel.compiled_tip(traced).function if traced is not None else None

    kernel = CompiledFunction("_step", "_python_step",
                              doc="The compiled RK4 step (None: the Python step); setting it sets the step "
                                  ":meth:`step` calls.")
    tip_kernel = CompiledFunction("_tip", "_python_tip",
                                  doc="The compiled tip kinematics (None: Python's); setting it sets the function "
                                      ":meth:`tip` calls.")

    def _step_args(self, closed: bool) -> tuple:
        """The compiled step's coefficient arguments (``step_args``) of the arm with (``closed``: the dynamics) or
        without its payload (none without a compiled step: the Python step takes none, and a plant's own dynamics
        may have none)."""
        if self._kernel is None:
            return ()
        return (self.dynamics if closed else self.empty).step_args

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
        return self._tip(self.x, *self.model.tip_args)

    def _python_tip(self, x, *coefficients) -> tuple:
        """:meth:`tip` in Python, of the compiled tip's arguments (the model's own ``coefficients``)."""
        return self.model.tip(*x)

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
        # the compiled step, or the Python step where there is none or it refused or diverged (where Python
        # raises, e.g. math.sin(inf), the C result is not finite): its result or its error
        self.x = self._step(self.x, t, dt, self.substeps, *self._step_args(self.closed >= 0.5))

    def _python_step(self, x, tau, dt: float, substeps: int, *coefficients) -> tuple:
        """The step in Python (:meth:`step`'s integrator) of the compiled step's arguments, the arm with or without
        its payload as the gripper is (the compiled step's ``coefficients``); raises where the state diverges."""
        model = self.dynamics if self.closed >= 0.5 else self.empty
        if self.integrator == "rk4":
            x = rk4_step(model, x, tau, dt, substeps)
        else:
            x = ivp_step(model, x, tau, dt)
        if not all_finite(x):
            raise FloatingPointError(f"plant state diverged to {x} under tau = {tau}")
        return x
