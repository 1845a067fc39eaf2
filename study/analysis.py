"""Figures of merit of the paper's experiments, and the closed-loop poles of a scenario. The torque peaks are per
joint the result records (``controller.tau[i]``); the lift's figures are of its z axis (the paper's).

Imports: :mod:`arm_app.direct`, :mod:`arm_app.scenarios`, :mod:`arm_app.wiring`, :mod:`fmu_controller.controller`,
:mod:`fmu_plant.arm`, numpy, scipy. Sized by the scenario's arm.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from fmu_controller.controller import closed_loop_poles
from fmu_plant.arm import InvalidParameterError

from arm_app.direct import closed_loop_rhs
from arm_app.wiring import deviation, vector_columns
from arm_app.scenarios import Scenario

__all__ = ["deviation", "exp1_metrics", "exp2_metrics", "linearised_poles", "axis_gain", "pole_table", "PoleReport"]


def exp1_metrics(sc: Scenario, result: np.ndarray, window: float = 0.5) -> dict:
    """Peak deviation per axis right after each corner, and the largest deviation elsewhere.

    A corner window is ``[t_c, t_c + window)`` for each velocity jump ``t_c``
    (the start is one); "elsewhere" is every sample outside those windows.
    """
    t = result["time"]
    dev = np.abs(deviation(result))
    in_window = np.zeros(t.size, dtype=bool)
    corners = []
    for k, tc in enumerate(sc.trajectory.corner_times):
        m = (t >= tc - 1e-12) & (t < tc + window - 1e-12)
        in_window |= m
        corners.append(dict(index=k, t=float(tc), peak_mm=(dev[m].max(axis=0) * 1e3).tolist()))
    away = dev[~in_window]
    return dict(corners=corners,
                corner_peak_mm=np.max([c["peak_mm"] for c in corners[1:4]], axis=0).tolist(),
                away_max_mm=(away.max(axis=0) * 1e3).tolist(),
                tau_peak=[float(np.abs(result[c]).max()) for c in vector_columns(result, "controller.tau")])


def exp2_metrics(sc: Scenario, result: np.ndarray, settle_from: float = 3.0) -> dict:
    """z deviation at the end, its worst value after ``settle_from``, and the torque peaks."""
    t = result["time"]
    dz = deviation(result)[:, 2]
    first = t <= sc.trajectory.t_start + sc.trajectory.t_acc + 1e-12
    tau = [result[c] for c in vector_columns(result, "controller.tau")]
    return dict(z_dev_end_mm=float(dz[-1] * 1e3),
                z_dev_max_after_mm=float(np.abs(dz[t >= settle_from - 1e-12]).max() * 1e3),
                settle_from=settle_from,
                z_dev_peak_mm=float(np.abs(dz).max() * 1e3),
                tau2_max_first_acc=float(tau[1][first].max()),
                tau_peak=[float(np.abs(tau_j).max()) for tau_j in tau])


def axis_gain(sc: Scenario, q) -> np.ndarray:
    r"""Ratio of true to commanded task acceleration at rest, ``Gamma = J M_true^-1 M_nom J^-1``.

    1 for a perfect model. With an unknown payload mass the true arm is
    heavier than the nominal one and the diagonal entries fall below 1.
    """
    true, nom = sc.model(), sc.model(sc.controller.nominal)
    J = true.jacobian(q)
    return J @ np.linalg.solve(true.mass_matrix(q), nom.mass_matrix(q) @ np.linalg.inv(J))


@dataclass
class PoleReport:
    q_eq: np.ndarray
    poles: np.ndarray
    gamma: np.ndarray
    axis_poles: np.ndarray      # 3rd-order model of the lift's axis (z) with its gain gamma (task-space; else empty)
    zeta_min: float


def linearised_poles(sc: Scenario, t_eq: float | None = None, eps: float = 1e-6) -> PoleReport:
    """Poles of the continuous closed loop linearised at its equilibrium at the end pose.

    The equilibrium ``(q, qd = 0, z)`` is found by root-finding on the
    closed-loop right-hand side (:func:`arm_app.direct.closed_loop_rhs`, with the
    scenario's controller, whichever it is) with the reference frozen at ``t_eq``
    (default: the scenario's end), then the Jacobian in ``q``, ``qd`` and the
    active integrators is taken by central differences. Sized by the arm: ``n`` joints, ``m`` task axes (the
    paper's arm or a described one); the start of the search is the inverse kinematics on the scenario's
    ``elbow`` branch.
    """
    # the estimator is a sampled unit: its 19-state loop is in tests/test_payload_estimation.py
    if getattr(sc.controller, "payload_estimation", False):
        raise InvalidParameterError("the continuous poles do not model the payload estimator; see docs/model.md")
    ctrl = sc.make_controller()
    true = sc.model()
    n, m = true.n, len(sc.task)
    t_eq = sc.t_end if t_eq is None else t_eq
    refs = sc.reference()(t_eq)
    active = list(ctrl.integrating)

    def rhs(s):
        return np.array(closed_loop_rhs(true, ctrl, s, *refs)[0])

    q_guess = true.inverse_kinematics(refs[0], elbow=sc.elbow)

    def eq_residual(v):
        s = np.concatenate([v[:n], np.zeros(n), v[n:]])
        r = rhs(s)
        # unknowns: q and the active integrators; inactive integrators are fixed at 0
        res = list(r[n:2 * n]) + [rhs_e for rhs_e, a in zip(r[2 * n:2 * n + m], active) if a]
        res += [v[n + i] for i in range(m) if not active[i]]
        return res

    sol = root(eq_residual, np.concatenate([q_guess, np.zeros(m)]), tol=1e-13)
    if not sol.success:
        raise RuntimeError(f"no equilibrium found at t = {t_eq}: {sol.message}")
    s_eq = np.concatenate([sol.x[:n], np.zeros(n), sol.x[n:]])
    idx = [i for i in range(2 * n)] + [2 * n + i for i in range(m) if active[i]]
    A = np.empty((len(idx), len(idx)))
    for col, j in enumerate(idx):
        d = np.zeros(2 * n + m)
        d[j] = eps
        A[:, col] = ((rhs(s_eq + d) - rhs(s_eq - d)) / (2 * eps))[idx]
    poles = np.linalg.eigvals(A)
    gamma = axis_gain(sc, s_eq[:n])
    if sc.controller_kind == "task-space":
        gz = ctrl.gains[m - 1]
        ax = closed_loop_poles(gz.g_pos, gz.g_vel, gz.K_I, gamma[m - 1, m - 1])
    else:
        ax = np.empty(0, dtype=complex)
    osc = poles[np.abs(poles.imag) > 1e-9]
    zeta = float(np.min(-osc.real / np.abs(osc))) if osc.size else 1.0
    return PoleReport(q_eq=s_eq[:n], poles=poles, gamma=gamma, axis_poles=ax, zeta_min=zeta)


def pole_table(report: PoleReport) -> list[tuple[float, float, float]]:
    """``(real, imag, zeta)`` of each pole with non-negative imaginary part, slowest first."""
    rows = []
    for p in sorted(report.poles, key=lambda z: -z.real):
        if p.imag < -1e-12:
            continue
        w = abs(p)
        rows.append((float(p.real), float(p.imag), float(-p.real / w) if w > 0 else 1.0))
    return rows

