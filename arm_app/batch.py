r"""Batched direct simulation: ``N`` task-space cases stepped at once on numpy arrays.

The arm's equations (:class:`fmu_plant.arm.ArmEquations`), the task-space control
law with integral action, anti-windup and the saturation test
(:func:`fmu_controller.controller.control_law`, :func:`~fmu_controller.controller.integral_rate`,
:func:`fmu_plant.arm.exceeds`) and RK4 (:func:`fmu_plant.integration.rk4_step`) are the
ones the scalar simulation runs, evaluated here with the numpy namespace on arrays
with one entry per case (:class:`fmu_plant.arm.ArmBatch`). The sampling is that of
:func:`arm_app.direct.simulate_direct`: at :math:`t_n = t_0 + n h` the law is
evaluated on the plant's state, the integral advances by forward Euler and the
plant integrates the saturated torque over :math:`[t_n, t_{n+1}]`.

A case that reaches a singular pose or whose torque or state stops being finite is
flagged (``failed``, ``reason``, ``t_failed``) and left out of the figures of merit
from then on; the batch goes on with the others.

Imports: :mod:`arm_app.scenarios`, :mod:`fmu_common.xp`, :mod:`fmu_controller.controller`, :mod:`fmu_plant.arm`,
:mod:`fmu_plant.plant`, numpy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmu_controller.controller import AxisGains, ControllerConfig, control_law, integral_rate, integrate
from fmu_common.xp import NUMPY
from fmu_plant.arm import ArmBatch, InvalidParameterError, exceeds
from fmu_plant.plant import rk4_step

from .scenarios import Scenario

__all__ = ["BATCH_SETTINGS", "SHARED", "BatchResult", "batch_key", "batch_refusal", "simulate_batch"]


@dataclass(frozen=True)
class BatchResult:
    r"""Figures of merit per case, and optionally their time series (arrays, case first).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times of the recorded samples, s (every ``every``-th communication point
        ``t0 + n h``; empty when no series were recorded).
    dev, tau : ndarray, shape (N, K, 3), or None
        Tip deviation :math:`p - p_{ref}` (m) and commanded torque (N m, before the
        plant's saturation) at those times; NaN after a case failed.
    plant_saturated : ndarray of bool, shape (N, K), or None
        Whether a commanded torque exceeds the plant's limit ``tau_max``.
    dev_max : ndarray, shape (N, 3)
        Largest :math:`|p - p_{ref}|` per axis over every sample, m.
    dev_final : ndarray, shape (N, 3)
        :math:`p - p_{ref}` at the last sample, m (NaN if the case failed).
    settling_time : ndarray, shape (N,)
        The first time from which :math:`\max_i |p_i - p_{ref,i}| \le` ``settle_band``
        at every later sample, s (``t0`` if always; NaN if not at the end or failed).
    tau_peak : ndarray, shape (N, 3)
        Largest commanded :math:`|\tau_j|` per joint, N m.
    saturation_time : ndarray, shape (N,)
        Time during which some commanded torque exceeds the plant's limit, s
        (samples times ``h``).
    failed : ndarray of bool, shape (N,)
    reason : tuple of str
        Why each case failed ("" if it did not).
    t_failed : ndarray, shape (N,)
        The time of the failing sample, s (NaN if none).
    """

    t: np.ndarray
    dev: np.ndarray | None
    tau: np.ndarray | None
    plant_saturated: np.ndarray | None
    dev_max: np.ndarray
    dev_final: np.ndarray
    settling_time: np.ndarray
    tau_peak: np.ndarray
    saturation_time: np.ndarray
    failed: np.ndarray
    reason: tuple
    t_failed: np.ndarray


def _common(cases: tuple, name: str):
    """The value of run setting ``name`` shared by every case (raises naming the first that differs)."""
    first = getattr(cases[0], name)
    for i, sc in enumerate(cases):
        if getattr(sc, name) != first:
            raise InvalidParameterError(
                f"simulate_batch needs one {name} for every case: case 0 has {first!r}, case {i} has "
                f"{getattr(sc, name)!r}")
    return first


def _per_case(values) -> tuple:
    """``[(a1, a2, a3) per case]`` -> ``(array of a1, array of a2, array of a3)``."""
    return tuple(np.array(v, dtype=float) for v in zip(*values, strict=True))


SHARED = ("trajectory", "h", "t_end", "substeps")   # run settings every case of one batch has in common
# the ``--set`` names (and every ``trajectory.*``) on which batch_refusal and batch_key depend: cases that
# agree on these share a batch (a sweep plans its chunks by them without building every scenario)
BATCH_SETTINGS = ("controller", "controller.payload_estimation", "integrator", "h", "t_end", "substeps",
                  "controller.feedforward")


def batch_refusal(sc: Scenario) -> str:
    """Why :func:`simulate_batch` cannot run scenario ``sc`` on its own, or ``""`` if it can.

    The batch runs the task-space controller without the payload estimator, integrated by ``rk4``;
    anything else (the joint-space controllers, ``controller.payload_estimation = true``,
    ``integrator = solve_ivp``, timed events such as exp2-pick-place's gripper) runs with
    :func:`arm_app.direct.simulate_direct`.
    """
    if sc.arm is not None:
        return f"simulate_batch runs the paper's arm, not the described arm {sc.arm!r} (scenario {sc.name})"
    if sc.events:
        return f"simulate_batch applies no timed events ({len(sc.events)} in scenario {sc.name})"
    if not isinstance(sc.controller, ControllerConfig):
        return f"simulate_batch runs the task-space controller, not {sc.controller_kind!r}"
    if sc.controller.payload_estimation:
        return "simulate_batch has no payload estimator (controller.payload_estimation = true)"
    if sc.integrator != "rk4":
        return f"simulate_batch integrates with rk4, not {sc.integrator!r}"
    return ""


def batch_key(sc: Scenario) -> tuple:
    """What cases of one batch must share: :data:`SHARED` and ``controller.feedforward`` (equal keys batch)."""
    return (*(getattr(sc, name) for name in SHARED), sc.controller.feedforward)


def _check(cases: tuple) -> None:
    if not cases:
        raise InvalidParameterError("simulate_batch needs at least one scenario")
    for i, sc in enumerate(cases):
        why = batch_refusal(sc)
        if why:
            raise InvalidParameterError(f"case {i}: {why} (run it with arm_app.direct.simulate_direct)")
        if sc.controller.feedforward != cases[0].controller.feedforward:
            raise InvalidParameterError(
                f"simulate_batch needs one controller.feedforward for every case: case 0 has "
                f"{cases[0].controller.feedforward!r}, case {i} has {sc.controller.feedforward!r}")
    for name in SHARED:
        _common(cases, name)


def simulate_batch(scenarios, t0: float = 0.0, every: int | None = None,
                   settle_band: float = 1e-3) -> BatchResult:
    r"""Simulate many task-space scenarios at once, each as :func:`arm_app.direct.simulate_direct` does.

    Parameters
    ----------
    scenarios : sequence of Scenario
        ``N`` cases. They may differ in everything the plant, the controller and
        its nominal model hold (payload and load model, geometry, inertias,
        friction, torque limits, gains, integral action and gains, anti-windup,
        singularity tolerance) and in the initial state; they must share the
        trajectory, ``h``, ``t_end``, ``substeps``, ``controller.feedforward``
        (:func:`batch_key`), the task-space controller without payload estimation
        and the ``rk4`` integrator (:func:`batch_refusal`).
    t0 : float
        Time of the first sample, s.
    every : int or None
        Record the time series of every ``every``-th sample (and the last one);
        ``None`` records none (figures of merit only, memory independent of the
        number of steps).
    settle_band : float
        Band of the settling time, m (on the largest axis deviation).

    Returns
    -------
    BatchResult
        The figures of merit of each case (and its series), in the order of
        ``scenarios``. Case ``i`` agrees with ``simulate_direct(scenarios[i])``
        to rounding (1e-12 m).

    Raises
    ------
    InvalidParameterError
        If the cases cannot share one batch (see ``scenarios``).

    Notes
    -----
    Per sample the cost is about 40 sines and cosines and 600 other numpy
    operations on arrays of length ``N``: above ``N`` of about 1000 the cost per
    case-step is nearly constant (``bench/bench_batch.py``). The series take
    ``7 N K`` 8-byte values (``K`` recorded samples); the figures of merit alone
    are ``O(N)``. numpy's elementwise operations are single-threaded: one batch
    uses one core.

    Examples
    --------
    >>> from arm_app.scenarios import build_scenario
    >>> cases = [build_scenario("exp2-integral", "mass", {"plant.m_load": m, "t_end": 0.2})
    ...          for m in (0.0, 10.0, 20.0)]
    >>> r = simulate_batch(cases)
    >>> r.dev_max.shape, bool(r.failed.any())
    ((3, 3), False)
    """
    cases = tuple(scenarios)
    _check(cases)
    if every is not None and (int(every) != every or every < 1):
        raise InvalidParameterError(f"every must be an integer >= 1 or None, got {every!r}")
    if not settle_band > 0.0:
        raise InvalidParameterError(f"settle_band must be > 0, got {settle_band!r}")
    sc0: Scenario = cases[0]
    N, steps, h, traj = len(cases), sc0.n_steps, sc0.h, sc0.trajectory
    plant = ArmBatch([sc.plant for sc in cases])
    nominal = ArmBatch([sc.controller.nominal for sc in cases])
    axis_gains = [sc.controller.gains() for sc in cases]
    gains = tuple(AxisGains(*_per_case([(g[i].g_pos, g[i].g_vel, g[i].K_I) for g in axis_gains]))
                  for i in range(3))
    integrating = tuple(g.K_I != 0.0 for g in gains)
    feedforward = sc0.controller.feedforward
    tol = np.array([sc.controller.singular_tol for sc in cases])
    tau_limit = _per_case([sc.controller.tau_max for sc in cases])
    anti_windup = np.array([sc.controller.anti_windup for sc in cases])
    x = _per_case([(*sc.q0, *sc.qd0) for sc in cases])
    z = (np.zeros(N), np.zeros(N), np.zeros(N))

    rec = [] if every is None else list(range(0, steps + 1, every))
    if rec and rec[-1] != steps:
        rec.append(steps)
    slot = {n: k for k, n in enumerate(rec)}
    K = len(rec)
    # stored sample-major, so that each sample writes contiguous rows; returned as (N, K, 3) views
    dev_s = np.full((K, 3, N), np.nan) if K else None
    tau_s = np.full((K, 3, N), np.nan) if K else None
    sat_s = np.zeros((K, N), dtype=bool) if K else None

    alive = np.ones(N, dtype=bool)
    reason = np.full(N, "", dtype=object)
    t_failed = np.full(N, np.nan)
    dev_max = np.zeros((3, N))
    tau_peak = np.zeros((3, N))
    n_saturated = np.zeros(N)
    last_out = np.full(N, -np.inf)       # last time outside the settling band

    def fail(mask, why: str, t: float, values=()) -> None:
        """Flag the live cases in ``mask``; their state (and ``values``) become NaN from now on."""
        new = mask & alive
        if new.any():
            reason[new] = f"{why} at t = {t:.6g} s"
            t_failed[new] = t
            alive[new] = False
            for v in (*x, *values):
                v[new] = np.nan

    with np.errstate(all="ignore"):      # failed cases carry inf/NaN; they are flagged, not raised
        for n in range(steps + 1):
            t = t0 + n * h
            p_ref, v_ref, a_ref = traj.evaluate(t)
            out = control_law(nominal, gains, feedforward, tol, tau_limit, x[:3], x[3:], p_ref, v_ref, a_ref, z)
            tau = out.tau
            fail(out.singular, "singular pose (r or |sin q3| below singular_tol)", t, tau)
            fail(~np.isfinite(tau[0] + tau[1] + tau[2]), "non-finite torque", t, tau)
            # from here on a failed case is NaN: NaN-ignoring maxima, False comparisons
            S = plant.shape(x[0], x[1], x[2])         # also the first RK4 stage's
            p = plant.kinematics(S)
            dev = (p[0] - p_ref[0], p[1] - p_ref[1], p[2] - p_ref[2])
            saturated = exceeds(tau, plant.tau_max)
            size = (np.abs(dev[0]), np.abs(dev[1]), np.abs(dev[2]))
            for i in range(3):
                np.fmax(dev_max[i], size[i], out=dev_max[i])
                np.fmax(tau_peak[i], np.abs(tau[i]), out=tau_peak[i])
            n_saturated += saturated
            outside = np.fmax(np.fmax(size[0], size[1]), size[2]) > settle_band
            np.copyto(last_out, t, where=outside)
            k = slot.get(n)
            if k is not None:
                for i in range(3):
                    dev_s[k, i] = dev[i]
                    tau_s[k, i] = tau[i]
                sat_s[k] = saturated
            if n == steps:
                break
            rate = integral_rate(NUMPY, out.e, integrating, anti_windup & out.saturated)
            z = integrate(z, h, rate)
            x = rk4_step(plant, x, plant.saturate(tau), h, sc0.substeps, S)
            fail(~np.isfinite(x[0] + x[1] + x[2] + x[3] + x[4] + x[5]), "plant state diverged", t + h)

    t_end = t0 + steps * h
    settled = np.where(last_out == -np.inf, t0, last_out + h)
    settled = np.where(alive & ~(last_out == t_end), settled, np.nan)
    return BatchResult(
        t=np.array([t0 + n * h for n in rec]), dev=None if dev_s is None else dev_s.transpose(2, 0, 1),
        tau=None if tau_s is None else tau_s.transpose(2, 0, 1),
        plant_saturated=None if sat_s is None else sat_s.T,
        dev_max=dev_max.T.copy(), dev_final=np.column_stack(dev), settling_time=settled,
        tau_peak=tau_peak.T.copy(), saturation_time=n_saturated * h, failed=~alive,
        reason=tuple(reason.tolist()), t_failed=t_failed)
