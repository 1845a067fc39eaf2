"""Direct (monolithic) simulation of a scenario: the reference for every FMU run.

The controller is sampled every ``h`` (zero-order hold on the torque). At
``t_n = t0 + n h`` the loop reads the plant's outputs, evaluates the
trajectory, evaluates the control law (zero delay), records, then advances
the controller's integral and integrates the plant over ``[t_n, t_{n+1}]``.

:func:`simulate_continuous` is the continuous-time loop (the control law
inside the ODE's right-hand side) solved by ``solve_ivp``: the limit of the
sampled loop as ``h -> 0``, and the setting in which the linearised error
dynamics are exactly the designed ones.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from fmu_controller.controller import TaskSpaceControllerCore, control_law
from fmu_plant.plant import ArmPlantCore

from .results import COLUMNS
from .scenarios import Scenario

__all__ = ["simulate_direct", "simulate_continuous"]


DTYPE = np.dtype([(c, np.float64) for c in COLUMNS])


def _as_structured(data: np.ndarray) -> np.ndarray:
    out = np.empty(data.shape[0], dtype=DTYPE)
    out.view(np.float64).reshape(data.shape)[:] = data
    return out


def simulate_direct(sc: Scenario, t0: float = 0.0, delay: bool = False) -> np.ndarray:
    """Run ``sc`` as one program with the same sampling as the co-simulation.

    Parameters
    ----------
    delay : bool
        Emulate a Jacobi co-simulation master: over ``[t_n, t_{n+1}]``, ``n >= 1``,
        the plant receives the control law of the *previous* inputs with the
        *current* integral state, ``tau(x_{n-1}, r_{n-1}, z_n)`` (what the
        controller FMU outputs when its outputs are read before its inputs are
        updated); over ``[t_0, t_1]`` it receives ``tau(x_0, r_0, z_0)`` from the
        initial propagation.

    Returns
    -------
    numpy structured array
        One row per communication point ``t0 + n h``, ``n = 0..N``, columns
        :data:`COLUMNS`; ``controller.tau`` is the torque sent to the plant.
    """
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps)
    ctrl = sc.make_controller()
    traj = sc.trajectory
    N, h = sc.n_steps, sc.h
    data = np.empty((N + 1, len(COLUMNS)))
    p_of = plant.model._p
    previous = None
    for n in range(N + 1):
        t = t0 + n * h
        x = plant.x
        q, qd = x[:3], x[3:]
        p_ref, v_ref, a_ref = traj.evaluate(t)
        c = ctrl.output(q, qd, p_ref, v_ref, a_ref)
        tau = c.tau
        if delay and previous is not None:
            # the law at the previous inputs with the current state; the error the
            # controller integrates stays the current one
            current = ctrl.last
            tau = ctrl.output(*previous).tau
            ctrl.last = current
        data[n] = (t, *x, *p_of(*q), *p_ref, *v_ref, *a_ref, *tau)
        if n == N:
            break
        previous = (q, qd, p_ref, v_ref, a_ref)
        ctrl.advance(h)
        plant.step(tau, h)
    return _as_structured(data)


def simulate_continuous(sc: Scenario, t_eval=None, rtol: float = 1e-10, atol: float = 1e-11,
                        max_step: float = np.inf) -> np.ndarray:
    """The continuous-time closed loop solved by DOP853 (no sampling, no hold).

    The state is ``(q, qd, z)`` with ``z`` the controller's integral; torque
    saturation and conditional integration act as in the sampled loop.
    """
    if sc.controller_kind != "task-space":
        raise NotImplementedError("the continuous reference is written for the task-space controller")
    if sc.controller.payload_estimation:
        raise NotImplementedError("the continuous reference has no payload estimator (a sampled unit)")
    ctrl = TaskSpaceControllerCore(sc.controller)
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0)
    model, traj, gains, cfg = plant.model, sc.trajectory, ctrl.gains, sc.controller

    def law(t, s):
        p_ref, v_ref, a_ref = traj.evaluate(t)
        return control_law(ctrl.model, gains, cfg.feedforward, cfg.singular_tol,
                           s[:3], s[3:6], p_ref, v_ref, a_ref, s[6:9]), (p_ref, v_ref, a_ref)

    def rhs(t, s):
        c, _ = law(t, s)
        tau = model.saturate(c.tau)
        qdd = model._fd(*s[:6], *tau)
        sat = any(abs(a) > m for a, m in zip(c.tau, cfg.tau_max))
        dz = [0.0 if (g.K_I == 0.0 or (cfg.anti_windup and sat)) else e for g, e in zip(gains, c.e)]
        return [*s[3:6], *qdd, *dz]

    if t_eval is None:
        t_eval = np.arange(sc.n_steps + 1) * sc.h
    t_eval = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), [*sc.q0, *sc.qd0, 0.0, 0.0, 0.0], method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise RuntimeError(f"continuous reference failed: {sol.message}")
    data = np.empty((t_eval.size, len(COLUMNS)))
    for n, (t, s) in enumerate(zip(sol.t, sol.y.T)):
        c, (p_ref, v_ref, a_ref) = law(t, s)
        data[n] = (t, *s[:6], *model._p(*s[:3]), *p_ref, *v_ref, *a_ref, *c.tau)
    return _as_structured(data)
