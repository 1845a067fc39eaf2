"""The task-space controller core on the planar two-link arm (fmu_plant/arms/planar2.toml), sized by its nominal
model: the linearised closed loop's poles are the LQR design's, a sampled closed loop tracks as designed, and the
compiled law is the Python law to the bit."""
import dataclasses
import math
import random

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linear_sum_assignment

from fmu_controller import law_kernel
from fmu_controller.controller import (TASK_MODEL, ControllerConfig, TaskSpaceControllerCore, closed_loop_poles,
                                       control_law, nominal_model)
from fmu_plant.arm import ArmModel, ArmParams, InvalidParameterError, SingularPoseError
from fmu_plant.chain import ChainDescription, ChainModel, Joint, Link, load_description

ARM = load_description("planar2")
ZERO = (0.0, 0.0)


def core_of(**kw) -> TaskSpaceControllerCore:
    return TaskSpaceControllerCore(ControllerConfig(nominal=kw.pop("nominal", ARM), **kw))


def closed_loop(core, plant, p_ref):
    """The continuous closed loop ``X = (q, qd, z)`` of the core's law (at its sample's inputs) on ``plant``."""
    n = plant.n

    def f(X):
        q, qd, z = tuple(X[:n]), tuple(X[n:2 * n]), tuple(X[2 * n:])
        core.z = z
        out = core.evaluate(q, qd, p_ref, ZERO, ZERO)
        return np.concatenate([qd, plant.forward_dynamics(q, qd, out.tau), core.integrand(out)])
    return f


def linearised(core, plant, q_star, eps=1e-6) -> np.ndarray:
    """The central-difference Jacobian of :func:`closed_loop` at rest at ``q_star``, the reference at its tip."""
    p_ref = tuple(float(v) for v in plant.tip_position(q_star))
    f = closed_loop(core, plant, p_ref)
    X0 = np.concatenate([q_star, np.zeros(2 * plant.n)])
    assert np.all(f(X0) == 0.0)                 # an equilibrium: u = 0, tau = g(q*)
    return np.column_stack([(f(X0 + eps * e) - f(X0 - eps * e)) / (2 * eps) for e in np.eye(X0.size)])


def design_poles(core) -> np.ndarray:
    """Per axis the poles of eq. (11)/(12) (:func:`closed_loop_poles`), and 0 for an axis' idle integrator."""
    out = [closed_loop_poles(g.g_pos, g.g_vel, g.K_I) if g.K_I != 0.0 else
           np.append(closed_loop_poles(g.g_pos, g.g_vel), 0.0) for g in core.gains]
    return np.sort_complex(np.concatenate(out))


def pole_error(a, b) -> float:
    """The largest relative distance of the poles ``a`` from ``b``, paired one to one (repeated poles too)."""
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return float(np.max(np.abs(a[rows] - b[cols]) / np.maximum(np.abs(b[cols]), 1.0)))


# ---------------------------------------------------------------------------- the law's model of the chain
def test_both_arms_provide_the_laws_model_and_the_chains_agrees_with_its_vector_methods():
    for model in (ArmModel(), ChainModel(ARM)):
        assert all(hasattr(model, name) for name in TASK_MODEL), model
    plant = ChainModel(ARM)
    rng = np.random.default_rng(3)
    for _ in range(100):
        q, qd, x = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3.0, 3.0, 2), rng.uniform(-5.0, 5.0, 2)
        if abs(math.sin(q[1])) < 0.05:
            continue
        q, qd, x = (tuple(map(float, v)) for v in (q, qd, x))
        P = plant.pose(q)
        p, v, a0 = plant.task_kinematics(P, qd)
        np.testing.assert_allclose(p, plant.tip_position(q), rtol=0, atol=1e-15)
        np.testing.assert_allclose(v, plant.jacobian(q) @ qd, rtol=0, atol=1e-13)
        np.testing.assert_allclose(a0, plant.jdot_qd(q, qd), rtol=0, atol=1e-13)
        np.testing.assert_allclose(plant.jacobian(q) @ plant.task_solve(P, x), x, rtol=0, atol=1e-11)
        np.testing.assert_allclose(plant.task_torque(q, qd, P, x), plant.inverse_dynamics(q, qd, x), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(plant.task_gravity(q, P), plant.gravity(q), rtol=0, atol=1e-13)
        assert not plant.task_singular(P, 1e-3) and plant.check_task_pose(q, P, 1e-3) is False
    with pytest.raises(SingularPoseError, match=r"^singular pose q = \(0\.3, 0\) rad: manipulability 0\.000e\+00"):
        plant.check_task_pose((0.3, 0.0), plant.pose((0.3, 0.0)), 1e-3)


# ---------------------------------------------------------------------------- the configuration, sized by the model
def test_the_configuration_takes_its_sizes_and_limits_from_the_chain():
    cfg = ControllerConfig(nominal=ARM, integral=True, dv_max=(math.inf, 0.5))
    assert (cfg.n, cfg.m) == (2, 2)
    assert cfg.dx_max == (0.01, 0.01) and cfg.u_max == (1.0, 1.0) and cfg.dv_max == (math.inf, 0.5)
    assert cfg.integral == (True, True) and cfg.K_I == (None, None)
    assert cfg.tau_max == (80.0, 40.0)                      # the description's joints'
    assert len(cfg.gains()) == 2
    # the paper's arm keeps its defaults, the limits its nominal model's
    paper = ControllerConfig()
    assert (paper.n, paper.m, paper.dx_max, paper.tau_max) == (3, 3, (0.01,) * 3, (500.0,) * 3)
    assert ControllerConfig(nominal=ArmParams(tau_max=(100.0, 200.0, 300.0))).tau_max == (100.0, 200.0, 300.0)


@pytest.mark.parametrize("changes, match", [
    (dict(dx_max=(0.01, 0.01, 0.01)), r"^dx_max must be 2 real numbers, got \(0\.01, 0\.01, 0\.01\)$"),
    (dict(tau_max=(1.0, 2.0, 3.0)), r"^tau_max must be 2 real numbers"),
    (dict(u_max=(1.0, -1.0)), r"^u_max\[2\] must be > 0, got -1\.0$"),
    (dict(integral=(True, True, True)), r"^integral must have 2 entries, got 3"),
    (dict(K_I=(-1.0, 1.0), integral=True), r"^K_I\[2\] = 1\.0 is not stable"),
    (dict(payload_estimation=True), r"^payload_estimation = true needs the paper's arm"),
    (dict(nominal="planar2"), r"^nominal must be ArmParams or a ChainDescription, got str$"),
    (dict(nominal=ChainDescription("three", (Link(0.5, 1.0),) * 3, (Joint(),) * 3)),
     r"needs as many joints as task axes, the nominal model has 3 joints and 2 task axes$"),
])
def test_a_configuration_that_does_not_fit_the_chain_is_refused(changes, match):
    with pytest.raises(InvalidParameterError, match=match):
        ControllerConfig(**{"nominal": ARM, **changes})


# ---------------------------------------------------------------------------- (a) the linearised closed loop
@pytest.mark.parametrize("q_star", [(0.4, 1.3), (-0.7, -1.9), (1.2, 0.5)])
@pytest.mark.parametrize("spec, pole_tol", [
    (dict(), 1e-8),                                                       # the paper's weights, no integral
    (dict(dx_max=(0.01, 0.02), dv_max=(math.inf, 0.5), u_max=(1.0, 2.0), integral=(True, True)), 1e-8),
    # critically damped: a double pole per axis moves as the square root of the differences' error
    (dict(dx_max=(0.005, 0.03), u_max=(3.0, 0.5), zeta_min=1.0, integral=(False, True), K_I=(None, -20.0)), 1e-4),
])
@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_with_the_exact_model_the_linearised_closed_loop_has_the_designed_poles(q_star, spec, pole_tol, load_model):
    arm = dataclasses.replace(ARM, load_model=load_model)
    core = core_of(nominal=arm, **spec)
    A, want = linearised(core, ChainModel(arm), np.array(q_star)), design_poles(core)
    poles = pole_error(np.linalg.eigvals(A), want)
    # the characteristic polynomial (well conditioned also where poles repeat): the product of the axes'
    poly, design = np.poly(A), np.poly(want).real
    coefficients = float(np.max(np.abs(poly - design) / np.maximum(np.abs(design), 1.0)))
    print(f"{load_model}, q* = {q_star}: poles {poles:.1e}, characteristic polynomial {coefficients:.1e} (relative)")
    assert poles < pole_tol, (np.linalg.eigvals(A), want)
    assert coefficients < 1e-8, (poly, design)


def test_with_a_wrong_model_the_poles_move():
    """The check above can fail: the payload (1 kg at the tip) left out of the nominal model moves the poles (no
    gravity here, so that the pose stays an equilibrium of the wrong model's loop)."""
    weightless = ChainDescription("weightless", ARM.links, ARM.joints, 0.0, ARM.base_height, m_load=ARM.m_load)
    light = ChainDescription("light", ARM.links, ARM.joints, 0.0, ARM.base_height, m_load=0.0)
    q_star = np.array((0.4, 1.3))
    exact, wrong = core_of(nominal=weightless, integral=True), core_of(nominal=light, integral=True)
    assert pole_error(np.linalg.eigvals(linearised(exact, ChainModel(weightless), q_star)), design_poles(exact)) < 1e-8
    got, want = np.linalg.eigvals(linearised(wrong, ChainModel(weightless), q_star)), design_poles(wrong)
    assert pole_error(got, want) > 1e-2


# ---------------------------------------------------------------------------- (b) a sampled closed loop
def rk4(plant, x, tau, dt):
    n = plant.n

    def f(s):
        return np.concatenate([s[n:], plant.forward_dynamics(s[:n], s[n:], tau)])
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def simulate(core, plant, q0, reference, t_end, h, qd0=None):
    """The core sampled at ``h`` (zero-order hold of its torque, saturated by the plant) on ``plant`` (RK4 over
    each sample) from ``q0, qd0`` (default: at rest): the times and the task errors ``e = p(q) - p_ref`` of the
    law's outputs."""
    x = np.concatenate([q0, np.zeros(plant.n) if qd0 is None else qd0])
    ts, es = [], []
    for k in range(int(round(t_end / h)) + 1):
        t = k * h
        q, qd = tuple(float(v) for v in x[:plant.n]), tuple(float(v) for v in x[plant.n:])
        out = core.output(q, qd, *reference(t))
        ts.append(t)
        es.append(out.e)
        core.advance(h)
        x = rk4(plant, x, plant.saturate(out.tau), h)
    return np.array(ts), np.array(es)


def axis_step_response(g, d, t):
    """The design's error of one axis after a reference step ``d`` at rest (no feedforward, no integral):
    ``e'' = g_vel e' + g_pos e``, ``e(0) = -d``."""
    A = np.array([[0.0, 1.0], [g.g_pos, g.g_vel]])
    return np.array([(expm(A * ti) @ np.array([-d, 0.0]))[0] for ti in t])


def test_a_step_in_x_and_z_follows_the_design():
    plant = ChainModel(ARM)
    q0 = np.array((0.4, 1.3))
    p0 = plant.tip_position(q0)
    step = np.array((0.02, -0.01))
    errors = {}
    for h in (2e-3, 1e-3):
        core = core_of(dx_max=(0.01, 0.02), u_max=(1.0, 2.0), feedforward=False)
        t, e = simulate(core, plant, q0, lambda t: (tuple(p0 + step), ZERO, ZERO), 1.5, h)
        want = np.column_stack([axis_step_response(g, d, t) for g, d in zip(core.gains, step)])
        errors[h] = np.max(np.abs(e - want), axis=0) / np.abs(step)
        print(f"step, h = {h * 1e3:g} ms: the largest deviation from the design is {errors[h][0]:.2%} (x) and "
              f"{errors[h][1]:.2%} (z) of the step")
    # the sampled loop is the design to O(h): a fraction of a percent of the step, halving with h
    assert np.all(errors[1e-3] < 5e-3), errors
    assert np.all(errors[1e-3] < 0.6 * errors[2e-3]), errors


def test_a_smooth_x_z_reference_is_tracked_with_feedforward_and_integral_action():
    plant = ChainModel(ARM)
    q0 = np.array((0.4, 1.3))
    c = plant.tip_position(q0) - np.array((0.1, 0.0))
    w, r = 2.0, 0.1                                             # a circle of 0.1 m at 2 rad/s through the start

    def reference(t):
        s, k = math.sin(w * t), math.cos(w * t)
        return ((c[0] + r * k, c[1] + r * s), (-r * w * s, r * w * k), (-r * w * w * k, -r * w * w * s))
    worst = {}
    for h in (2e-3, 1e-3):
        core = core_of(integral=True)
        # on the reference at the start: at its velocity
        t, e = simulate(core, plant, q0, reference, 2 * math.pi / w, h, plant.solve_jacobian(q0, reference(0.0)[1]))
        worst[h] = float(np.max(np.abs(e)))
        print(f"circle, h = {h * 1e3:g} ms: largest |e| {worst[h] * 1e6:.1f} um")
    # exact linearisation and feedforward: the design's error is zero; the sample hold's is O(h) (measured: 48 um
    # at h = 2 ms, 24 um at 1 ms, against a radius of 0.1 m)
    assert worst[1e-3] < 3e-5, worst
    assert 0.4 < worst[1e-3] / worst[2e-3] < 0.6, worst


# ---------------------------------------------------------------------------- (c) the compiled law
def random_case(r: random.Random):
    cfg = ControllerConfig(nominal=ARM, dx_max=tuple(r.uniform(0.002, 0.05) for _ in range(2)),
                           dv_max=tuple(r.choice([math.inf, r.uniform(0.05, 1.0)]) for _ in range(2)),
                           u_max=tuple(r.uniform(0.5, 5.0) for _ in range(2)), zeta_min=r.choice([0.0, 1.0]),
                           integral=tuple(r.random() < 0.5 for _ in range(2)), feedforward=r.random() < 0.5)
    q = [r.uniform(-math.pi, math.pi) for _ in range(2)]
    if r.random() < 0.1:
        q[1] = r.choice([0.0, r.uniform(-2e-3, 2e-3)])       # a straight elbow, or near it
    inputs = (tuple(q), tuple(r.uniform(-8.0, 8.0) for _ in range(2)),
              *(tuple(r.uniform(-1.0, 1.0) for _ in range(2)) for _ in range(3)))
    return cfg, inputs, tuple(r.uniform(-0.1, 0.1) for _ in range(2))


def test_the_compiled_law_is_the_python_law_to_the_bit():
    assert law_kernel.compiled_chain_law(True, 2).function is not None
    r = random.Random(20)
    checked = singular = 0
    for _ in range(400):
        cfg, inputs, z = random_case(r)
        compiled, python = TaskSpaceControllerCore(cfg), TaskSpaceControllerCore(cfg)
        assert compiled.kernel is not None
        python.kernel = None
        outs = []
        for core in (compiled, python):
            core.z = z
            try:
                outs.append(core.evaluate(*inputs))
            except SingularPoseError as exc:
                outs.append(str(exc))
        a, b = outs
        if isinstance(a, str):
            assert a == b
            singular += 1
            continue
        assert (a.tau, a.e, a.ed, a.u, a.saturated) == (b.tau, b.e, b.ed, b.u, b.saturated)
        assert all(type(v) is float for v in (*a.tau, *a.e, *a.u))
        # and the core's law is control_law with the nominal model
        direct = control_law(nominal_model(ARM), compiled.gains, cfg.feedforward, cfg.singular_tol, cfg.tau_max,
                             *inputs, z)
        assert direct.tau == a.tau
        checked += 1
    assert checked > 300 and singular > 5


# ---------------------------------------------------------------------------- the state
def test_the_state_is_the_integral_of_each_axis_and_the_velocity_filter_of_each_joint():
    core = core_of(integral=True, velocity_filter=50.0)
    q = (0.4, 1.3)
    p = tuple(float(v) for v in ChainModel(ARM).tip_position(q))
    core.output(q, (0.1, -0.2), (p[0] + 0.01, p[1] - 0.02), ZERO, ZERO)
    core.advance(1e-3)
    state = core.get_state()
    assert len(state) == 2 + 5
    assert state[:2] == pytest.approx((-1e-5, 2e-5), rel=1e-9)
    other = core_of(integral=True, velocity_filter=50.0)
    other.set_state(state)
    assert other.get_state() == state


def test_the_plain_c_controller_of_the_chain_is_the_core_to_the_bit():
    """The gains, the law of one sample (the singular pose a status) and the integrators' sample as plain C
    (:func:`~fmu_controller.law_kernel.chain_c_source`), along sampled closed loops with random settings."""
    from plain_c import Unit, bits

    from fmu_common.codegen import STATUS_OK

    functions = (law_kernel.gains_function(2), law_kernel.output_function(2), law_kernel.advance_function(2))
    unit = Unit(law_kernel.chain_c_source(2), functions, "tsc_")
    r = random.Random(7)
    samples = singular = 0
    for _ in range(100):
        cfg, (q, qd, *_), z = random_case(r)
        cfg = cfg.with_updates(anti_windup=r.random() < 0.5, tau_max=(r.uniform(5.0, 100.0), r.uniform(5.0, 60.0)))
        status, gains = unit("gains", cfg.dx_max, cfg.dv_max, cfg.u_max, cfg.zeta_min,
                             [float(i) for i in cfg.integral], [0.0 if k is None else k for k in cfg.K_I])
        core = TaskSpaceControllerCore(cfg)
        assert status == STATUS_OK and bits(gains) == bits(core.gain_values)
        core.z = z
        m = core.model
        for _ in range(10):
            q, qd = tuple(q), tuple(qd)
            p_ref, v_ref, a_ref = (tuple(r.uniform(-1.0, 1.0) for _ in range(2)) for _ in range(3))
            status, out = unit("output", q, qd, p_ref, v_ref, a_ref, core.z, core.gain_values, float(cfg.feedforward),
                               cfg.tau_max, cfg.singular_tol, m.coefficient_values, 1.0)
            try:
                py = core.output(q, qd, p_ref, v_ref, a_ref)
            except SingularPoseError:
                assert status == law_kernel.STATUS_SINGULAR
                singular += 1
                break
            assert status == STATUS_OK
            assert bits(out) == bits((*py.tau, *py.e, *py.ed, *py.u, float(py.saturated)))
            status, znew = unit("advance", core.z, py.e, float(py.saturated), core.gain_values,
                                float(cfg.anti_windup), 1e-3)
            core.advance(1e-3)
            assert status == STATUS_OK and bits(znew) == bits(core.z)
            samples += 1
            q = tuple(v + 1e-3 * w for v, w in zip(q, qd))
    assert samples > 800 and singular > 0
