"""The task-space controller: gains against Riccati, stability of K_I, exact linearisation."""
import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.direct import simulate_continuous, simulate_direct
from cosim.scenarios import build_scenario
from fmu_controller.controller import (ControllerConfig, TaskSpaceControllerCore, closed_loop_poles,
                                       integral_gain_rule, lqr_gains, lqr_gains_riccati, same_floats)
from fmu_plant.arm import (ArmModel, ArmParams, InvalidInputError, InvalidParameterError,
                           SingularPoseError)


# ---------------------------------------------------------------------------- gains
@pytest.mark.parametrize("dx, dv, um", [(0.01, math.inf, 1.0), (0.001, 0.05, 2.0), (0.2, 0.3, 7.0),
                                        (1e-4, math.inf, 0.5), (0.05, 1e-3, 10.0)])
def test_closed_form_gains_equal_riccati(dx, dv, um):
    g = lqr_gains(dx, dv, um)
    g_are = lqr_gains_riccati(dx, dv, um)
    np.testing.assert_allclose(g, g_are, rtol=1e-9)


def test_paper_gains():
    """q = 1e4, q_v = 0, p = 1 give g = -100 and -sqrt(200)."""
    g1, g2 = lqr_gains(0.01, math.inf, 1.0)
    assert g1 == pytest.approx(-100.0, abs=1e-12)
    assert g2 == pytest.approx(-math.sqrt(200.0), abs=1e-12)
    # relative damping of the designed axis: 1/sqrt(2)
    poles = closed_loop_poles(g1, g2)
    np.testing.assert_allclose(sorted(poles.imag), [-math.sqrt(50), math.sqrt(50)], atol=1e-12)
    np.testing.assert_allclose(poles.real, -math.sqrt(50), atol=1e-12)


def test_integral_rule_and_paper_sign():
    g1, g2 = lqr_gains(0.01, math.inf, 1.0)
    assert integral_gain_rule(g1, g2) == pytest.approx(1e4 / (5 * -math.sqrt(200)), rel=1e-12)
    # the paper's K_I = 350: stable with the negative sign, unstable with the positive one
    assert closed_loop_poles(g1, g2, -350.0).real.max() < 0
    assert closed_loop_poles(g1, g2, +350.0).real.max() > 0
    with pytest.raises(InvalidParameterError, match=r"K_I\[3\] = 350\.0 is not stable.*use -350"):
        ControllerConfig(integral=(False, False, True), K_I=(None, None, 350.0))
    # Routh-Hurwitz bound |K_I| < g1 g2 = 1414.2
    with pytest.raises(InvalidParameterError, match=r"K_I\[1\] = -1500\.0 destabilises.*1414\.21"):
        ControllerConfig(integral=(True, False, False), K_I=(-1500.0, None, None))
    assert closed_loop_poles(g1, g2, -1414.0).real.max() < 0
    assert closed_loop_poles(g1, g2, -1415.0).real.max() > 0


def test_zeta_min_removes_overshoot():
    cfg = ControllerConfig(zeta_min=1.0)
    g = cfg.gains()[0]
    poles = closed_loop_poles(g.g_pos, g.g_vel)
    np.testing.assert_allclose(poles.imag, 0.0, atol=1e-6)
    assert g.g_vel == pytest.approx(-20.0, abs=1e-12)
    # the same gains come from a finite dv_max (Section 3: "choosing a small x_{i+n,max}")
    # g2^2 = 2 sqrt(q/p) + q_v/p  ->  q_v = 400 - 200 = 200  ->  dv_max = 1/sqrt(200)
    assert lqr_gains(0.01, 1 / math.sqrt(200.0), 1.0)[1] == pytest.approx(-20.0, abs=1e-9)


@pytest.mark.parametrize("kw, match", [
    (dict(dx_max=(0.01, -1, 0.01)), r"dx_max\[2\] must be > 0, got -1\.0"),
    (dict(u_max=(1, 1, math.inf)), r"u_max\[3\] must be > 0 and finite, got inf"),
    (dict(dv_max=(math.nan, 1, 1)), r"dv_max\[1\] must be > 0 \(inf allowed\), got nan"),
    (dict(integral=(1, 0, 0)), r"integral\[1\] must be a Boolean, got 1"),
    (dict(zeta_min=-0.5), r"zeta_min must be >= 0, got -0\.5"),
    (dict(singular_tol=0.0), r"singular_tol must be in \(0, 1\), got 0\.0"),
])
def test_invalid_controller_parameters(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        ControllerConfig(**kw)


# ---------------------------------------------------------------------------- the law
def test_linearisation_gives_commanded_task_acceleration():
    """With the nominal model equal to the arm, p_dd = u exactly (eq. 5, 6), at any state."""
    params = ArmParams(I2=(0.1, 1.4, 1.35), lc3=0.3, friction=(1.0, 2.0, 3.0))
    arm = ArmModel(params)
    ctrl = TaskSpaceControllerCore(ControllerConfig(nominal=params, integral=(True, True, True)))
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(100):
        q = rng.uniform(-2, 2, 3)
        qd = rng.uniform(-2, 2, 3)
        refs = rng.normal(size=(3, 3))
        ctrl.set_state(rng.normal(size=3) * 0.01)
        try:
            out = ctrl.output(q, qd, *refs)
        except SingularPoseError:
            continue
        qdd = arm.forward_dynamics(q, qd, out.tau)
        pdd = arm.jacobian(q) @ qdd + arm.jdot_qd(q, qd)
        np.testing.assert_allclose(pdd, out.u, atol=1e-9 * max(1.0, np.abs(out.u).max()))
        checked += 1
    assert checked > 80


def test_nan_inputs_are_named():
    ctrl = TaskSpaceControllerCore()
    with pytest.raises(InvalidInputError, match=r"input qd\[2\] = nan is not finite"):
        ctrl.output([0, 0.5, -1], [0, math.nan, 0], [1, 0, 1], [0, 0, 0], [0, 0, 0])
    with pytest.raises(InvalidInputError, match=r"input a_ref\[3\] = inf is not finite"):
        ctrl.output([0, 0.5, -1], [0, 0, 0], [1, 0, 1], [0, 0, 0], [0, 0, math.inf])


def test_singular_pose_is_an_error_not_nan():
    ctrl = TaskSpaceControllerCore()
    with pytest.raises(SingularPoseError, match=r"elbow straight or folded"):
        ctrl.output([0.0, 0.4, 0.0], [0, 0, 0], [1.6, 0, 1.0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(SingularPoseError, match=r"from the waist axis"):
        ctrl.output([0.0, math.pi / 3, math.pi / 3], [0, 0, 0], [0, 0, 1.6], [0, 0, 0], [0, 0, 0])


def test_anti_windup_holds_integrator_while_saturated():
    cfg = ControllerConfig(integral=(True, True, True), tau_max=(1.0, 1.0, 1.0))
    ctrl = TaskSpaceControllerCore(cfg)
    out = ctrl.output([0.0, 0.7, -1.5], [0, 0, 0], [0.9, 0.0, 0.9], [0, 0, 0], [0, 0, 0])
    assert out.saturated  # gravity alone needs far more than 1 N m
    assert ctrl.advance(0.01) is False           # held: the state did not change
    assert ctrl.z == (0.0, 0.0, 0.0)
    free = TaskSpaceControllerCore(replace(cfg, anti_windup=False))
    out = free.output([0.0, 0.7, -1.5], [0, 0, 0], [0.9, 0.0, 0.9], [0, 0, 0], [0, 0, 0])
    assert free.advance(0.01) is True
    np.testing.assert_allclose(free.z, 0.01 * np.array(out.e), rtol=1e-15)
    plain = TaskSpaceControllerCore(replace(cfg, integral=(False, False, False)))
    plain.output([0.0, 0.7, -1.5], [0, 0, 0], [0.9, 0.0, 0.9], [0, 0, 0], [0, 0, 0])
    assert plain.advance(0.01) is False and plain.z == (0.0, 0.0, 0.0)


def test_same_floats_tells_the_sign_of_zero_and_a_nan_only_by_itself():
    assert same_floats((1.5, -0.0, 0.0), (1.5, -0.0, 0.0))
    assert not same_floats((1.5, 0.0), (1.5, -0.0)) and (1.5, 0.0) == (1.5, -0.0)
    assert not same_floats((float("nan"),), (float("nan"),))
    assert not same_floats((1.0, 2.0), (1.0, 2.0 + 2**-51))


# ---------------------------------------------------------------------------- closed loop
@dataclass(frozen=True)
class Circle:
    """A smooth reference with exact acceleration, for the analytic closed-loop test."""
    c: tuple = (0.9, 0.1, 1.0)
    radius: float = 0.1
    w: float = 1.5

    def evaluate(self, t):
        s, co = math.sin(self.w * t), math.cos(self.w * t)
        r, w = self.radius, self.w
        return ((self.c[0], self.c[1] + r * co, self.c[2] + r * s),
                (0.0, -r * w * s, r * w * co),
                (0.0, -r * w * w * co, -r * w * w * s))


@pytest.mark.parametrize("integral", [False, True])
def test_perfect_model_error_follows_designed_linear_dynamics(integral):
    """With a perfect model (continuous loop), e(t) = expm(A t) e(0) per axis, exactly."""
    sc = build_scenario("exp2", "mass", {"plant.m_load": 0.0, "t_end": 2.0})
    traj = Circle()
    ctrl = replace(sc.controller, feedforward=True, integral=(integral,) * 3)
    arm = ArmModel(sc.plant)
    p0, v0, _ = traj.evaluate(0.0)
    e0 = np.array([0.004, -0.003, 0.006])     # initial position error
    q0 = tuple(arm.inverse_kinematics(np.array(p0) + e0, elbow="up"))
    sc = replace(sc, trajectory=traj, controller=ctrl, q0=q0)
    t = np.linspace(0.0, 2.0, 201)
    r = simulate_continuous(sc, t_eval=t, rtol=1e-12, atol=1e-13)
    e = np.column_stack([r[f"plant.p[{i}]"] - r[f"trajectory.p_ref[{i}]"] for i in (1, 2, 3)])
    # qd0 = 0 so the initial velocity error is -v_ref(0)
    ed0 = -np.array(v0)
    for i, g in enumerate(ctrl.gains()):
        if integral:
            A = np.array([[0, 1, 0], [0, 0, 1], [g.K_I, g.g_pos, g.g_vel]])
            x0 = np.array([0.0, e0[i], ed0[i]])
            ana = np.array([(expm(A * tk) @ x0)[1] for tk in t])
        else:
            A = np.array([[0, 1], [g.g_pos, g.g_vel]])
            ana = np.array([(expm(A * tk) @ np.array([e0[i], ed0[i]]))[0] for tk in t])
        np.testing.assert_allclose(e[:, i], ana, rtol=0, atol=1e-9)
    assert np.abs(e[:, 2]).max() > 5e-3  # the test is not trivially zero


def test_sampled_loop_approaches_continuous_loop():
    """The 1 ms ZOH loop stays within an O(h) band of the continuous loop (exp2, no payload)."""
    sc = build_scenario("exp2", "mass", {"plant.m_load": 0.0, "t_end": 2.5})
    d = simulate_direct(sc)
    c = simulate_continuous(sc, max_step=1e-3)
    err = max(np.abs(d[f"plant.p[{i}]"] - c[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
    # the ZOH delays the control by h/2 on average: with a 0.5 m/s reference and
    # a 10 rad/s loop the deviation scales like v h; 1 mm is a loose engineering band
    assert 1e-7 < err < 1e-3
    sc2 = replace(sc, h=5e-4)
    err2 = max(np.abs(simulate_direct(sc2)[f"plant.p[{i}]"][::2] - c[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
    assert err2 < 0.6 * err  # at least linear convergence in h
