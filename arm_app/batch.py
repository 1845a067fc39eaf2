r"""Batched direct simulation: ``N`` task-space cases of one arm stepped at once on numpy arrays.

The equations, the law and the step are the scalar simulation's (:func:`arm_app.direct.simulate_direct`),
evaluated with the numpy namespace on arrays with one entry per case (:func:`fmu_plant.plant.batch_model`); the
sizes are the arm's model's. What a batch may vary, its failures per case and its cost: ``docs/sweeps.md``.

Imports: :mod:`arm_app.scenarios`, :mod:`fmu_common.xp`, :mod:`fmu_controller.controller`, :mod:`fmu_plant.arm`,
:mod:`fmu_plant.plant`, numpy.
"""
from __future__ import annotations

import operator
from dataclasses import dataclass
from functools import reduce

import numpy as np

from fmu_controller.controller import AxisGains, ControllerConfig, control_law, integral_rate, integrate
from fmu_common.xp import NUMPY
from fmu_plant.arm import InvalidParameterError, exceeds
from fmu_plant.plant import batch_model, rk4_step

from .scenarios import Scenario

__all__ = ["BATCH_SETTINGS", "SHARED", "BatchResult", "batch_key", "batch_refusal", "simulate_batch"]


@dataclass(frozen=True)
class BatchResult:
    r"""Figures of merit per case, and optionally their time series (arrays, case first), for an arm of ``n``
    joints and ``m`` task axes (the paper's arm: ``n = m = 3``, axes x, y, z; a planar chain: axes x, z).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times of the recorded samples, s (every ``every``-th communication point
        ``t0 + n h``; empty when no series were recorded).
    dev : ndarray, shape (N, K, m), or None
        Tip deviation :math:`p - p_{ref}` per task axis at those times, m; NaN after a case failed.
    tau : ndarray, shape (N, K, n), or None
        Commanded torque per joint (before the plant's saturation) at those times, N m; NaN after a case failed.
    plant_saturated : ndarray of bool, shape (N, K), or None
        Whether a commanded torque exceeds the plant's limit ``tau_max``.
    dev_max : ndarray, shape (N, m)
        Largest :math:`|p - p_{ref}|` per axis over every sample, m.
    dev_final : ndarray, shape (N, m)
        :math:`p - p_{ref}` at the last sample, m (NaN if the case failed).
    settling_time : ndarray, shape (N,)
        The first time from which :math:`\max_i |p_i - p_{ref,i}| \le` ``settle_band``
        at every later sample, s (``t0`` if always; NaN if not at the end or failed).
    tau_peak : ndarray, shape (N, n)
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
    """``[(a1, .., ak) per case]`` -> ``(array of a1, .., array of ak)``."""
    return tuple(np.array(v, dtype=float) for v in zip(*values, strict=True))


def task_config(sc: Scenario) -> ControllerConfig | None:
    """The task-space controller's configuration of scenario ``sc``: its ``controller`` if that is a
    :class:`~fmu_controller.controller.ControllerConfig`, or the ``controller`` such a configuration holds (a
    described arm's, :func:`fmu_controller.parameters.described_controller_config`); None for any other
    controller."""
    c = sc.controller
    if not isinstance(c, ControllerConfig):
        c = getattr(c, "controller", None)
    return c if isinstance(c, ControllerConfig) else None


SHARED = ("trajectory", "h", "t_end", "substeps")   # run settings every case of one batch has in common
# the ``--set`` names (and every ``trajectory.*``) on which batch_refusal and batch_key depend: cases that
# agree on these share a batch (a sweep plans its chunks by them without building every scenario)
BATCH_SETTINGS = ("controller", "controller.payload_estimation", "integrator", "h", "t_end", "substeps",
                  "controller.feedforward", "plant.substeps")      # plant.substeps: a described arm's substeps


def batch_refusal(sc: Scenario) -> str:
    """Why :func:`simulate_batch` cannot run scenario ``sc`` on its own, or ``""`` if it can.

    The batch runs the task-space controller without the payload estimator, integrated by ``rk4``;
    anything else (the joint-space controllers, ``controller.payload_estimation = true``,
    ``integrator = solve_ivp``, timed events such as exp2-pick-place's gripper) runs with
    :func:`arm_app.direct.simulate_direct`.
    """
    if sc.events:
        return f"simulate_batch applies no timed events ({len(sc.events)} in scenario {sc.name})"
    cfg = task_config(sc)
    if cfg is None:
        return f"simulate_batch runs the task-space controller, not {sc.controller_kind!r}"
    if cfg.payload_estimation:
        return "simulate_batch has no payload estimator (controller.payload_estimation = true)"
    if sc.integrator != "rk4":
        return f"simulate_batch integrates with rk4, not {sc.integrator!r}"
    return ""


def batch_key(sc: Scenario) -> tuple:
    """What cases of one batch must share: :data:`SHARED` and ``controller.feedforward`` (equal keys batch)."""
    return (*(getattr(sc, name) for name in SHARED), task_config(sc).feedforward)


def _check(cases: tuple) -> None:
    if not cases:
        raise InvalidParameterError("simulate_batch needs at least one scenario")
    for i, sc in enumerate(cases):
        why = batch_refusal(sc)
        if why:
            raise InvalidParameterError(f"case {i}: {why} (run it with arm_app.direct.simulate_direct)")
        ff, ff0 = task_config(sc).feedforward, task_config(cases[0]).feedforward
        if ff != ff0:
            raise InvalidParameterError(
                f"simulate_batch needs one controller.feedforward for every case: case 0 has "
                f"{ff0!r}, case {i} has {ff!r}")
    for name in SHARED:
        _common(cases, name)


def _sizes(plant, nominal, cases: tuple, configs: tuple) -> tuple[int, int]:
    """``(n, m)`` of the batch: the plant's, checked against the nominal model's and each case's initial state."""
    n, m = plant.n, plant.m
    if (nominal.n, nominal.m) != (n, m):
        raise InvalidParameterError(f"the controller's nominal model has {nominal.n} joints and {nominal.m} task "
                                    f"axes, the plant {n} and {m}")
    for i, (sc, cfg) in enumerate(zip(cases, configs)):
        for name, v in (("q0", sc.q0), ("qd0", sc.qd0), ("controller.tau_max", cfg.tau_max)):
            if len(v) != n:
                raise InvalidParameterError(f"case {i}: {name} has {len(v)} values, the arm has {n} joints")
    return n, m


def simulate_batch(scenarios, t0: float = 0.0, every: int | None = None,
                   settle_band: float = 1e-3) -> BatchResult:
    r"""Simulate many task-space scenarios of one arm at once, each as :func:`arm_app.direct.simulate_direct`
    does.

    At :math:`t_n = t_0 + n h` the law is evaluated on the plant's state, the integral advances by forward
    Euler and the plant integrates the saturated torque over :math:`[t_n, t_{n+1}]`. A case that reaches a
    singular pose or whose torque or state stops being finite is flagged (``failed``, ``reason``,
    ``t_failed``) and left out of the figures of merit from then on; the batch goes on with the others.

    Parameters
    ----------
    scenarios : sequence of Scenario
        ``N`` cases of one arm: every ``plant`` an :class:`~fmu_plant.arm.ArmParams` (the paper's arm) or every
        one a :class:`~fmu_plant.chain.ChainDescription` of one number of joints. Read of each: ``plant``,
        ``controller`` (a :class:`~fmu_controller.controller.ControllerConfig` or a configuration holding one
        as ``controller``: :func:`task_config`), ``q0``, ``qd0``, ``h``, ``t_end``, ``substeps``,
        ``trajectory`` (its ``evaluate(t)`` gives ``m`` coordinates each of position, velocity and
        acceleration: the arm's task axes), ``events`` and ``integrator``. They may differ in everything the
        plant, the controller and its nominal model hold (payload and load model, geometry, inertias,
        friction, torque limits, gains, integral action and gains, anti-windup, singularity tolerance) and in
        the initial state; they must share the trajectory, ``h``, ``t_end``, ``substeps``,
        ``controller.feedforward`` (:func:`batch_key`), the task-space controller without payload estimation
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
        ``scenarios``, sized by the arm (``n`` joints, ``m`` task axes). Case ``i``
        agrees with the scalar simulation of ``scenarios[i]`` to rounding (1e-12 m).

    Raises
    ------
    InvalidParameterError
        If the cases cannot share one batch (see ``scenarios``), or their sizes do not
        fit the arm (the nominal model's, the initial state's, the trajectory's).

    Notes
    -----
    Per sample of the paper's arm the cost is about 40 sines and cosines and 600
    other numpy operations on arrays of length ``N``, of the planar two-link arm
    (the generic chain's equations) about twice as many: above ``N`` of a few
    thousand the cost per case-step is nearly constant (``bench/bench_batch.py``). The
    series take ``(2 m + n) N K`` 8-byte values and ``N K`` Booleans (``K``
    recorded samples); the figures of merit alone are ``O(N)``. numpy's
    elementwise operations are single-threaded: one batch uses one core.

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
    configs = tuple(task_config(sc) for sc in cases)
    N, steps, h, reference = len(cases), sc0.n_steps, sc0.h, sc0.reference()     # along the arm's task axes
    plant = batch_model([sc.plant for sc in cases])
    nominal = batch_model([c.nominal for c in configs])
    n, m = _sizes(plant, nominal, cases, configs)
    axis_gains = [c.gains() for c in configs]
    gains = tuple(AxisGains(*_per_case([(g[i].g_pos, g[i].g_vel, g[i].K_I) for g in axis_gains]))
                  for i in range(m))
    integrating = tuple(g.K_I != 0.0 for g in gains)
    feedforward = configs[0].feedforward
    tol = np.array([c.singular_tol for c in configs])
    tau_limit = _per_case([c.tau_max for c in configs])
    anti_windup = np.array([c.anti_windup for c in configs])
    x = _per_case([(*sc.q0, *sc.qd0) for sc in cases])
    z = tuple(np.zeros(N) for _ in range(m))
    singular_reason = f"singular pose ({nominal.SINGULAR_WHEN})"
    sizes = tuple(len(v) for v in reference(t0))
    if sizes != (m, m, m):
        raise InvalidParameterError(f"the trajectory gives {sizes} coordinates of position, velocity and "
                                    f"acceleration; the arm has {m} task axes (project the reference onto them)")

    rec = [] if every is None else list(range(0, steps + 1, every))
    if rec and rec[-1] != steps:
        rec.append(steps)
    slot = {k: j for j, k in enumerate(rec)}
    K = len(rec)
    # stored sample-major, so that each sample writes contiguous rows; returned as (N, K, m|n) views
    dev_s = np.full((K, m, N), np.nan) if K else None
    tau_s = np.full((K, n, N), np.nan) if K else None
    sat_s = np.zeros((K, N), dtype=bool) if K else None

    alive = np.ones(N, dtype=bool)
    reason = np.full(N, "", dtype=object)
    t_failed = np.full(N, np.nan)
    dev_max = np.zeros((m, N))
    tau_peak = np.zeros((n, N))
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

    def finite(values):
        return np.isfinite(reduce(operator.add, values))

    with np.errstate(all="ignore"):      # failed cases carry inf/NaN; they are flagged, not raised
        for k in range(steps + 1):
            t = t0 + k * h
            p_ref, v_ref, a_ref = reference(t)
            out = control_law(nominal, gains, feedforward, tol, tau_limit, x[:n], x[n:], p_ref, v_ref, a_ref, z)
            tau = out.tau
            fail(out.singular, singular_reason, t, tau)
            fail(~finite(tau), "non-finite torque", t, tau)
            # from here on a failed case is NaN: NaN-ignoring maxima, False comparisons
            P = plant.pose(x[:n])                     # also the first RK4 stage's
            p = plant.task_position(P)
            dev = tuple(pi - ri for pi, ri in zip(p, p_ref))
            saturated = exceeds(tau, plant.tau_max)
            size = tuple(np.abs(d) for d in dev)
            for i in range(m):
                np.fmax(dev_max[i], size[i], out=dev_max[i])
            for j in range(n):
                np.fmax(tau_peak[j], np.abs(tau[j]), out=tau_peak[j])
            n_saturated += saturated
            outside = reduce(np.fmax, size) > settle_band
            np.copyto(last_out, t, where=outside)
            r = slot.get(k)
            if r is not None:
                for i in range(m):
                    dev_s[r, i] = dev[i]
                for j in range(n):
                    tau_s[r, j] = tau[j]
                sat_s[r] = saturated
            if k == steps:
                break
            rate = integral_rate(NUMPY, out.e, integrating, anti_windup & out.saturated)
            z = integrate(z, h, rate)
            x = rk4_step(plant, x, plant.saturate(tau), h, sc0.substeps, P)
            fail(~finite(x), "plant state diverged", t + h)

    t_end = t0 + steps * h
    settled = np.where(last_out == -np.inf, t0, last_out + h)
    settled = np.where(alive & ~(last_out == t_end), settled, np.nan)
    return BatchResult(
        t=np.array([t0 + k * h for k in rec]), dev=None if dev_s is None else dev_s.transpose(2, 0, 1),
        tau=None if tau_s is None else tau_s.transpose(2, 0, 1),
        plant_saturated=None if sat_s is None else sat_s.T,
        dev_max=dev_max.T.copy(), dev_final=np.column_stack(dev), settling_time=settled,
        tau_peak=tau_peak.T.copy(), saturation_time=n_saturated * h, failed=~alive,
        reason=tuple(reason.tolist()), t_failed=t_failed)
