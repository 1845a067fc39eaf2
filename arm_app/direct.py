"""Direct (monolithic) simulation of a scenario, the reference of every FMU run: :func:`simulate_direct` (sampled
every ``h`` as the co-simulation) and :func:`simulate_continuous` (the continuous-time loop), of the paper's arm
or of an arm described as data. Sized by the arm: ``n`` joints, ``m`` task axes, the controller's integral; the
recorded row is :func:`scenario_columns` (the paper arm's :data:`arm_app.wiring.COLUMNS`).

May import: :mod:`fmu_plant`, :mod:`cosim.results`, :mod:`arm_app.scenarios`, :mod:`arm_app.wiring`.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from dataclasses import replace

from fmu_plant.arm import ArmModel, InvalidParameterError
from fmu_plant.plant import ArmPlantCore

from cosim.results import MemoryRecorder, Observer, RunInterrupted, StopRequest, observing

from .scenarios import Scenario
from .wiring import COLUMNS, columns, declared_variables

__all__ = ["simulate_direct", "simulate_continuous", "closed_loop_step", "closed_loop_rhs", "scenario_columns"]


def scenario_columns(sc: Scenario) -> tuple[str, ...]:
    """The columns of ``sc``'s result: ``time`` and the recorded vectors of its arm's units
    (:func:`arm_app.wiring.columns` of their declared variables; the paper arm's :data:`COLUMNS`)."""
    return COLUMNS if sc.arm is None else columns(declared_variables(sc.arm))


def simulate_direct(sc: Scenario, t0: float = 0.0, delay: bool = False, observers: Sequence[Observer] | None = None,
                    stop: StopRequest | None = None) -> np.ndarray | None:
    """Run ``sc`` as one program with the same sampling as the co-simulation.

    The controller is sampled every ``h`` (zero-order hold on the torque). At ``t_n = t0 + n h`` the loop reads
    the plant's outputs, evaluates the trajectory, evaluates the control law (zero delay), records, then advances
    the controller's integral and integrates the plant over ``[t_n, t_{n+1}]``.

    Every controller of the scenario (task-space, joint PID, computed torque) is
    stepped through its core's public interface: ``output``, then ``advance``,
    then the plant's ``step`` (:func:`closed_loop_step`).

    Parameters
    ----------
    delay : bool
        Emulate a Jacobi co-simulation master: over ``[t_n, t_{n+1}]``, ``n >= 1``,
        the plant receives the control law of the *previous* inputs with the
        *current* integral state, ``tau(x_{n-1}, r_{n-1}, z_n)`` (what the
        controller FMU outputs when its outputs are read before its inputs are
        updated); over ``[t_0, t_1]`` it receives ``tau(x_0, r_0, z_0)`` from the
        initial propagation. A payload estimator sees the controller's own command of the
        step, the law at the current inputs (what the controller FMU's ``doStep`` gives it).
    observers : list of :class:`cosim.results.Observer`, optional
        Each sees the :func:`scenario_columns`, every row as it is computed, then
        ``finished()`` or ``failed(reason)`` (an exception or an interruption, after
        the last row computed), as the co-simulation master's observers do
        (:func:`cosim.results.observing`): a :class:`cosim.results.ResultWriter`
        streams the run to disk. Without observers the rows are recorded in memory
        (:class:`cosim.results.MemoryRecorder`) and returned.
    stop : StopRequest, optional
        Checked between steps: once its ``reason`` is set, the run raises
        :class:`cosim.results.RunInterrupted` (the time of the last row in it).

    The scenario's timed events on the plant apply as in the FMU master, before the step from the first
    ``t_n >= time``: on an arm parameter (``plant.m_load``) the plant's model changes and its state and
    gripper stay; on the gripper input ``plant.grip`` the command is held from then on, and the plant's
    ``grip`` acts on it at the start of every later step (as the plant FMU's ``doStep`` does).

    Returns
    -------
    numpy structured array or None
        Without ``observers``: one row per communication point ``t0 + n h``,
        ``n = 0..N``, columns :func:`scenario_columns`; ``controller.tau`` is the torque sent
        to the plant. With ``observers``: None.
    """
    memory = MemoryRecorder() if observers is None else None
    observers = [memory] if memory is not None else list(observers)
    stop = StopRequest() if stop is None else stop
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps,
                         sensor=sc.sensor)
    ctrl = sc.make_controller()
    reference = sc.reference()          # along the arm's task axes
    N, h = sc.n_steps, sc.h
    at, grips = _plant_events(sc, t0)
    arm = sc.plant
    previous = grip = None
    n_q = len(sc.q0)                    # joints: the plant's outputs are q (n_q), then qd (n_q)
    with observing(observers, scenario_columns(sc), N + 1) as record:
        for n in range(N + 1):
            t = t0 + n * h
            if n in at:                 # a timed event on the arm: a new model, the same state and gripper
                x, closed = plant.x, plant.closed
                arm = replace(arm, **at[n])
                plant = ArmPlantCore(arm, q0=sc.q0, qd0=sc.qd0, integrator=sc.integrator, substeps=sc.substeps,
                                     sensor=sc.sensor)
                plant.x, plant.closed = x, closed
            grip = grips.get(n, grip)
            tip = plant.tip
            x = plant.measured(n)       # the plant's outputs q, qd (its state without a sensor model)
            refs = reference(t)
            tau = ctrl.output(x[:n_q], x[n_q:], *refs).tau
            if delay and previous is not None:
                # the law at the previous inputs with the current state; the error the
                # controller integrates stays the current one
                tau = ctrl.evaluate(*previous).tau
            p_ref, v_ref, a_ref = refs
            row = (*x, *tip()[0], *p_ref, *v_ref, *a_ref, *tau)
            for observe in record:
                observe(t, row)
            if n == N:
                break
            if stop.reason is not None:
                raise RunInterrupted(stop.reason, t)
            if delay:
                previous = (x[:n_q], x[n_q:], *refs)
            if grip is not None:            # the gripper acts at t_n, before the step (before any event: closed)
                plant.grip(grip)
            closed_loop_step(plant, ctrl, tau, h)
    return memory.result() if memory is not None else None


def _plant_events(sc: Scenario, t0: float) -> tuple[dict[int, dict], dict[int, float]]:
    """``{step: {arm field: value}}`` and ``{step: grip}`` of the scenario's events, each at the step
    from the first ``t_n >= time`` before the end (InvalidParameterError for an event on anything else). The arm's
    fields: every :class:`~fmu_plant.arm.ArmParams` field, of a described arm's the scalar ones the plant FMU
    declares under the same name (``m_load``, ``g``, ``base_height``, ``load_model``)."""
    import math
    from dataclasses import fields

    arm = {f.name for f in fields(type(sc.plant))}
    if sc.arm is not None:
        arm &= {v.name for v in declared_variables(sc.arm)["plant"]}
    out: dict[int, dict] = {}
    grips: dict[int, float] = {}
    for t, inst, var, value in sorted(sc.events, key=lambda e: e[0]):
        if inst != "plant" or (var not in arm and var != "grip"):
            raise InvalidParameterError(f"event {t:g}:{inst}.{var}: the direct simulation applies events on the "
                                        f"plant's arm parameters and its gripper input only; run it through the FMUs")
        n = max(0, math.ceil((t - t0) / sc.h - 1e-9))
        if n < sc.n_steps:
            if var == "grip":
                grips[n] = float(value)
            else:
                out.setdefault(n, {})[var] = value
    return out, grips


def closed_loop_step(plant: ArmPlantCore, ctrl, tau, h: float) -> None:
    """One sample of the closed loop after the controller's ``output``: its integral advances over ``h``
    (its estimator, if any, sees the torque of that last ``output``, as in the controller FMU) and the plant
    integrates ``tau`` (held, saturated) over ``h`` (``tau`` is that output's, or with a loop delay the
    law's at the previous inputs)."""
    ctrl.advance(h)
    plant.step(tau, h)


def closed_loop_rhs(plant: ArmModel, ctrl, s, p_ref, v_ref, a_ref):
    r"""The continuous closed loop :math:`\dot s` at ``s = (q, qd, z)`` (``n``, ``n`` and the controller's
    ``len(ctrl.integrating)`` values), and the law's output.

    .. math:: \dot q = \dot q, \quad \ddot q = f_{plant}(q, \dot q, \mathrm{sat}(\tau)), \quad
              \dot z = \text{integral\_rate}(e, \text{anti-windup})

    with :math:`\tau` the law of controller core ``ctrl`` (any: task-space or joint) at
    integral state ``z``; ``ctrl``'s state is set to ``z``. Used by
    :func:`simulate_continuous` and the pole analysis.
    """
    n, k = plant.n, len(ctrl.integrating)
    ctrl.set_state(s[2 * n:2 * n + k])
    out = ctrl.output(s[:n], s[n:2 * n], p_ref, v_ref, a_ref)
    qdd = plant.joint_acceleration(*s[:2 * n], *plant.saturate(out.tau))
    return [*s[n:2 * n], *qdd, *ctrl.integrand(out)], out


def simulate_continuous(sc: Scenario, t_eval=None, rtol: float = 1e-10, atol: float = 1e-11,
                        max_step: float = np.inf) -> np.ndarray:
    """The continuous-time closed loop solved by DOP853 (no sampling, no hold): the control law inside the ODE's
    right-hand side, the limit of the sampled loop as ``h -> 0``, in which the linearised error dynamics are
    exactly the designed ones.

    The state is ``(q, qd, z)`` with ``z`` the controller's integral; torque
    saturation and conditional integration act as in the sampled loop
    (:func:`closed_loop_rhs`). Works for every controller of the scenario.
    """
    if getattr(sc.controller, "payload_estimation", False):
        raise NotImplementedError("the continuous reference has no payload estimator (a sampled unit)")
    ctrl = sc.make_controller()
    model, reference = sc.model(), sc.reference()

    def rhs(t, s):
        return closed_loop_rhs(model, ctrl, s, *reference(t))[0]

    if t_eval is None:
        t_eval = np.arange(sc.n_steps + 1) * sc.h
    t_eval = np.asarray(t_eval, dtype=float)
    n = model.n
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), [*sc.q0, *sc.qd0, *(0.0,) * len(ctrl.integrating)], method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise RuntimeError(f"continuous reference failed: {sol.message}")
    cols = scenario_columns(sc)
    data = np.empty((t_eval.size, len(cols)))
    for row, (t, s) in enumerate(zip(sol.t, sol.y.T)):
        refs = reference(t)
        out = closed_loop_rhs(model, ctrl, s, *refs)[1]
        data[row] = (t, *s[:2 * n], *model.tip(*s[:2 * n])[0], *refs[0], *refs[1], *refs[2], *out.tau)
    return data.view(np.dtype([(c, np.float64) for c in cols])).reshape(t_eval.size)
