"""The plant's step equations, written once over any array namespace: the classical Runge-Kutta step of a model of
``n`` joints (:func:`rk4_step`), its adaptive reference (:func:`ivp_step`) and the gripper's capture of the payload
(:func:`capture`). The compiled steps (:mod:`fmu_plant.kernel`, :mod:`fmu_plant.chain_kernel`) are traced from them.

Imports: :mod:`fmu_common.bounds`, :mod:`fmu_common.xp`, numpy (scipy inside :func:`ivp_step`).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from fmu_common.bounds import Bounds
from fmu_common.xp import MATH

__all__ = ["ForwardDynamics", "capture", "rk4_step", "rk4_substep", "rk4_sizes", "ivp_step", "INTEGRATORS",
           "MAX_SUBSTEPS", "SUBSTEPS"]

INTEGRATORS = ("rk4", "solve_ivp")
MAX_SUBSTEPS = 1000
SUBSTEPS = Bounds(integer=True, min=1, max=MAX_SUBSTEPS)     # RK4 sub-steps per communication step


class ForwardDynamics(Protocol):
    """What :func:`rk4_step` integrates: a model of ``n`` joints and ``m`` task coordinates
    (:class:`~fmu_plant.arm.ArmModel`, :class:`~fmu_plant.arm.ArmBatch`,
    :class:`~fmu_plant.pinocchio_arm.PinocchioArm`, :class:`~fmu_plant.chain.ChainModel`,
    :class:`~fmu_plant.chain.ChainBatch`). The plant core compiles the step of dynamics that also say how they
    are traced (``kernels``, with ``step_args``: ``docs/architecture.md``, "What an arm provides")."""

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
