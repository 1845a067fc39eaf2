"""The online payload estimator: its regressor, convergence, zero payload, a payload step, saturation."""
import math
from dataclasses import replace

import numpy as np
import pytest

from arm_app.direct import simulate_direct
from study.experiments import replay_payload_estimate, simulate_payload_step
from study.payload_report import run_estimating
from arm_app.scenarios import build_scenario
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.payload_estimator import EstimatorSettings, PayloadEstimator, payload_torque
from fmu_plant.arm import ArmModel, ArmParams, InvalidParameterError
from fmu_plant.plant import ArmPlantCore

ON = {"controller.payload_estimation": True}


def hold(m_load, settings, t_end=1.5, h=1e-3, tau_max=(500.0, 500.0, 500.0), commanded=False, noise=0.0):
    """The arm at the start pose of exp2 holding still with ``m_load`` kg at the tip, under the
    task-space law (no estimate in it), observed by a stand-alone estimator; returns t, m_hat.
    ``commanded``: feed the estimator the commanded instead of the applied torque (to show why not);
    ``noise``: standard deviation of white noise on the velocities the estimator sees, rad/s."""
    rng = np.random.default_rng(7)
    sc = build_scenario("exp2", "mass", {"plant.m_load": m_load, "plant.tau_max": tau_max,
                                         "controller.tau_max": tau_max})
    plant = ArmPlantCore(sc.plant, q0=sc.q0)
    ctrl = TaskSpaceControllerCore(sc.controller)
    est = PayloadEstimator(sc.controller.nominal, settings, tau_max)
    p0 = sc.trajectory.evaluate(0.0)
    n_end = int(round(t_end / h))
    m = np.empty(n_end + 1)
    sat = 0
    for n in range(n_end + 1):
        x = plant.x
        m[n] = est.m_hat
        out = ctrl.output(x[:3], x[3:], *p0)
        sat += out.saturated
        if n == n_end:
            break
        qd = np.array(x[3:]) + noise * rng.normal(size=3)
        est.update(x[:3], qd, out.tau if commanded else est.applied(out.tau), h)
        ctrl.advance(h)
        plant.step(out.tau, h)
    return np.arange(n_end + 1) * h, m, sat


# ---------------------------------------------------------------------------- regressor
def test_unit_tip_mass_terms_are_those_of_a_point_mass():
    """The model differences the estimator uses are J^T J, g J^T e_z, and J^T (pdd + g e_z)."""
    rng = np.random.default_rng(3)
    nominal = ArmParams(m2=21.0, I3=(0.1, 1.2, 1.15), friction=(0.3, 0.2, 0.1))
    est = PayloadEstimator(nominal, EstimatorSettings(10.0, 50.0, 0.0, 0.0, 100.0), (500.0,) * 3)
    bare = ArmModel(nominal)
    unit = ArmModel(nominal.with_updates(m_load=1.0))
    for _ in range(50):
        q, qd, qdd = rng.uniform(-2, 2, 3), rng.normal(size=3), rng.normal(size=3)
        J = bare.jacobian(q)
        pi0, beta0, w, betaL = est.regressor(q, qd)
        np.testing.assert_allclose(w, J.T @ J @ qd, atol=1e-12)
        np.testing.assert_allclose(pi0, bare.mass_matrix(q) @ qd, atol=1e-12)
        pdd = J @ qdd + bare.jdot_qd(q, qd)
        np.testing.assert_allclose(unit.inverse_dynamics(q, qd, qdd) - bare.inverse_dynamics(q, qd, qdd),
                                   payload_torque(bare, q, pdd, 1.0), atol=1e-10)
        # the momentum balance (M) with the unit mass: d/dt(w) - beta_L = payload torque, by differences
        eps = 1e-6
        q1, qd1 = q + eps * qd, qd + eps * qdd
        dw = (est.regressor(q1, qd1)[2] - w) / eps
        np.testing.assert_allclose(dw - betaL, payload_torque(bare, q, pdd, 1.0), atol=2e-4)


# ---------------------------------------------------------------------------- convergence
@pytest.mark.parametrize("m_load", [5.0, 12.0, 30.0])
def test_estimate_converges_to_the_payload_at_the_designed_rate(m_load):
    """Holding still (30 kg saturates tau2 at first): the error decays as exp(-lambda_m t), the rate
    measured to 0.1 %; m_hat follows m_L (1 - exp(-lambda_m t)) (two samples late) to 1 % of m_L and
    ends within 1e-5."""
    lam = 10.0
    t, m, _ = hold(m_load, EstimatorSettings(lam, 5 * lam, 0.0, 0.0, 100.0))
    err = m_load - m
    i1, i2 = np.searchsorted(t, [0.1, 0.5])
    assert math.log(err[i1] / err[i2]) / (t[i2] - t[i1]) == pytest.approx(lam, rel=1e-3)
    # two samples late: the sample [t_k, t_k+1] is closed at t_k+1, and its estimate acts from there
    assert np.abs(m - m_load * -np.expm1(-lam * np.maximum(t - 2e-3, 0.0))).max() < 0.01 * m_load
    assert abs(m[-1] - m_load) < 1e-5 * m_load


def test_no_payload_stays_at_zero_even_without_the_lower_bound():
    """With m_min = -inf allowed in the test, the unprojected estimate of no payload stays below 1 g."""
    t, m, _ = hold(0.0, EstimatorSettings(10.0, 50.0, 0.0, -math.inf, 100.0))
    assert np.abs(m).max() < 1e-3
    # and with the projection (the default bounds), exactly zero or above
    t, m, _ = hold(0.0, EstimatorSettings(10.0, 50.0, 0.0, 0.0, 100.0))
    assert m.min() == 0.0 and m.max() < 1e-3


def test_regressor_filter_smooths_velocity_noise():
    """White noise of 1e-3 rad/s on every measured velocity: the estimate of 20 kg stays within 0.2 %
    after 1 s with the rule's lambda_f = 5 lambda_m (0.12 % measured), and the spread more than doubles
    with an 8 times wider filter."""
    spread = {}
    for lam_f in (50.0, 400.0):
        t, m, _ = hold(20.0, EstimatorSettings(10.0, lam_f, 0.0, 0.0, 100.0), t_end=2.0, noise=1e-3)
        spread[lam_f] = np.abs(m[t >= 1.0] - 20.0).max()
    assert spread[50.0] < 0.04 and spread[400.0] > 2 * spread[50.0]


def test_saturation_does_not_corrupt_the_estimate():
    """tau2 limited to 350 N m: the law saturates for a long time; with the applied torque the estimate
    is right (0.2 %), with the commanded one it would be off by more than 10 %."""
    lim = (500.0, 350.0, 500.0)
    settings = EstimatorSettings(10.0, 50.0, 0.0, 0.0, 100.0)
    t, m, sat = hold(20.0, settings, tau_max=lim, t_end=1.0)
    assert sat > 200
    assert abs(m[-1] - 20.0) < 0.04
    _, m_cmd, _ = hold(20.0, settings, tau_max=lim, t_end=1.0, commanded=True)
    assert abs(m_cmd[-1] - 20.0) > 2.0


def test_payload_step_mid_run_is_tracked():
    """exp2-estimation, the 20 kg load let go at 3 s, or 10 kg more picked up: the estimate follows
    within 1 % in 0.6 s, and the deviation returns below 2 mm."""
    sc = build_scenario("exp2-estimation", "mass", {"t_end": 5.0})
    for m_after in (0.0, 30.0):
        t, dev, m = simulate_payload_step(sc, 3.0, m_after)
        assert abs(m[t <= 3.0][-1] - 20.0) < 0.02
        after = t >= 3.6 - 1e-12
        assert np.abs(m[after] - m_after).max() < 0.01 * 20.0
        assert np.abs(dev[t >= 4.5, 2]).max() < 2e-3
        assert np.abs(dev[(t > 3.0) & (t < 3.6), 2]).max() > 5e-3       # the step was felt


# ---------------------------------------------------------------------------- the controller core
def test_law_with_the_estimate_is_eq7_with_the_payload_in_the_nominal_model():
    """tau_(7)(u) + m J^T (u + g e_z) is eq. (7) built on the arm with m at the tip (to 1e-9 N m)."""
    rng = np.random.default_rng(5)
    est_core = TaskSpaceControllerCore(ControllerConfig(payload_estimation=True))
    heavy = TaskSpaceControllerCore(ControllerConfig(nominal=ArmParams(m_load=13.0)))
    est_core.set_state((0.0,) * 3 + (13.0,) + (0.0,) * 13)
    for _ in range(20):
        q = (rng.uniform(-1, 1), rng.uniform(0.3, 1.2), rng.uniform(-2.5, -0.5))
        args = (q, rng.normal(size=3), rng.uniform(0.5, 1.0, 3), rng.normal(size=3), rng.normal(size=3))
        a, b = est_core.output(*args), heavy.output(*args)
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9)
        assert a.m_load_hat == 13.0 and np.array_equal(a.u, b.u)


def test_estimation_off_is_the_paper_controller_to_the_bit():
    a = simulate_direct(build_scenario("exp2", "mass"))
    b = simulate_direct(build_scenario("exp2", "mass", {"controller.payload_estimation": False}))
    assert np.array_equal(a.view(np.float64), b.view(np.float64))


def test_exp2_estimation_meets_the_issue_targets():
    sc = build_scenario("exp2-estimation", "mass")
    r = simulate_direct(sc)
    t = r["time"]
    m = replay_payload_estimate(sc, r)
    dz = r["plant.p[3]"] - r["trajectory.p_ref[3]"]
    assert np.abs(m[t >= 2.05 - 1e-12] - 20.0).max() < 0.2           # within 1 % before the stop
    assert np.abs(dz[t >= 2.5]).max() < 2e-3
    assert np.abs(dz).max() < 0.05                                     # against 277 mm without it


def test_replay_reproduces_the_controllers_estimate_to_the_bit():
    sc = build_scenario("exp2-estimation", "mass", {"t_end": 1.0})
    r = simulate_direct(sc)
    ctrl, plant = sc.make_controller(), ArmPlantCore(sc.plant, q0=sc.q0)
    used = []
    for n in range(sc.n_steps + 1):
        out = ctrl.output(plant.x[:3], plant.x[3:], *sc.trajectory.evaluate(n * sc.h))
        used.append(out.m_load_hat)
        ctrl.advance(sc.h)
        plant.step(out.tau, sc.h)
    assert np.array_equal(replay_payload_estimate(sc, r), used)


def test_core_state_rolls_back_to_the_bit():
    sc = build_scenario("exp2-estimation", "mass")
    ctrl, plant = sc.make_controller(), ArmPlantCore(sc.plant, q0=sc.q0)

    def run(n0, n1):
        outs = []
        for n in range(n0, n1):
            out = ctrl.output(plant.x[:3], plant.x[3:], *sc.trajectory.evaluate(n * sc.h))
            outs.append((out.tau, out.m_load_hat))
            ctrl.advance(sc.h)
            plant.step(out.tau, sc.h)
        return outs

    run(0, 300)
    saved, x = ctrl.get_state(), plant.x
    assert len(saved) == 3 + 14 and saved[3] > 1.0
    first = run(300, 600)
    ctrl.set_state(saved)
    plant.x = x
    assert run(300, 600) == first


def test_estimator_parameters_are_checked():
    with pytest.raises(InvalidParameterError, match=r"estimator_bandwidth must be >= 0 rad/s.*-1\.0"):
        ControllerConfig(payload_estimation=True, estimator_bandwidth=-1.0)
    with pytest.raises(InvalidParameterError, match=r"regressor_bandwidth must be >= 0 rad/s and finite.*got inf"):
        ControllerConfig(regressor_bandwidth=math.inf)
    with pytest.raises(InvalidParameterError, match=r"m_load_hat_min must be >= 0 kg.*-5\.0"):
        ControllerConfig(m_load_hat_min=-5.0)
    with pytest.raises(InvalidParameterError, match=r"m_load_hat_min <= m_load_hat0 <= m_load_hat_max.*120"):
        ControllerConfig(m_load_hat0=120.0)
    with pytest.raises(InvalidParameterError, match=r"payload_estimation must be a Boolean, got 'yes'"):
        ControllerConfig(payload_estimation="yes")
    with pytest.raises(InvalidParameterError, match=r"estimator state must have 14 entries, got 3"):
        TaskSpaceControllerCore(ControllerConfig(payload_estimation=True)).set_state((0.0,) * 6)
    # the rules: lambda_m = sqrt(-g_pos) of the slowest axis, lambda_f = 5 lambda_m
    s = ControllerConfig(u_max=(1.0, 1.0, 0.25)).estimator()
    assert s.bandwidth == pytest.approx(5.0, abs=1e-12) and s.regressor_bandwidth == pytest.approx(25.0, abs=1e-12)


# ---------------------------------------------------------------------------- the FMU
def _est_scenario(**ov):
    return build_scenario("exp2-estimation", "mass", {"t_end": 1.5, **ov})


@pytest.mark.parametrize("algorithm, delay, ov", [("gauss-seidel", False, {}), ("jacobi", True, {}),
                                                   ("gauss-seidel", False, {"plant.load_com": (0.1, 0.0, 0.0),
                                                                            "controller.estimator": "iv",
                                                                            "controller.estimate_com": True})])
def test_cosimulation_equals_direct_simulation_to_the_bit(fmus, algorithm, delay, ov):
    from arm_app.systems import RECORD, scenario_system
    from cosim.master import CoSimulation

    sc = _est_scenario(**ov)
    record = [*RECORD, "controller.m_load_hat"]
    cosim = CoSimulation(scenario_system(sc), sc.h, algorithm, record=record).run(sc.t_end)
    direct = simulate_direct(sc, delay=delay)
    for name in direct.dtype.names:
        assert np.abs(cosim[name] - direct[name]).max() == 0.0, name
    if not delay:     # the FMU's output is the estimate each torque was computed with
        assert np.array_equal(cosim["controller.m_load_hat"], replay_payload_estimate(sc, direct))
    assert abs(cosim["controller.m_load_hat"][-1] - 20.0) < 0.2


def _controller_unit(fmus, sc, suffix):
    from cosim.fmu import FmuUnit
    from arm_app.mapping import fmu_parameters

    unit = FmuUnit(fmus["TaskSpaceController"], f"controller{suffix}")
    unit.initialize(0.0, sc.t_end, fmu_parameters(sc)["controller"])
    return unit


def _feed(unit, ref, sc, n0, n1):
    """Drive the controller FMU with the recorded inputs of ``ref``; return its outputs per step."""
    names = [f"{k}[{i}]" for k in ("q", "qd") for i in (1, 2, 3)]
    refs = [f"{k}[{i}]" for k in ("p_ref", "v_ref", "a_ref") for i in (1, 2, 3)]
    outs = []
    for n in range(n0, n1):
        unit.set({**{k: ref[f"plant.{k}"][n] for k in names}, **{k: ref[f"trajectory.{k}"][n] for k in refs}})
        outs.append(tuple(unit.get(["tau[1]", "tau[2]", "tau[3]", "m_load_hat"])))
        unit.step(n * sc.h, sc.h)
    return outs


def test_fmu_state_rolls_back_to_the_bit(fmus):
    sc = _est_scenario()
    ref = simulate_direct(sc)
    unit = _controller_unit(fmus, sc, "a")
    try:
        before = _feed(unit, ref, sc, 0, 300)
        state = unit.get_state()
        first = _feed(unit, ref, sc, 300, 600)
        unit.set_state(state)
        assert _feed(unit, ref, sc, 300, 600) == first
        blob = unit.serialize_state(state)
        unit.free_state(state)
    finally:
        unit.close()
    # the torques are those of the direct simulation, and the estimate had moved
    taus = np.array([o[:3] for o in before + first])
    want = np.column_stack([ref[f"controller.tau[{i}]"][:600] for i in (1, 2, 3)])
    assert np.array_equal(taus, want) and first[0][3] > 15.0
    fresh = _controller_unit(fmus, sc, "b")
    try:
        s = fresh.deserialize_state(blob)
        fresh.set_state(s)
        fresh.free_state(s)
        assert _feed(fresh, ref, sc, 300, 600) == first
    finally:
        fresh.close()


def test_fmu_defaults_leave_estimation_off_and_bad_tuning_is_refused(fmus):
    from fmpy import read_model_description

    from cosim.fmu import FMICallException, FmuUnit

    md = read_model_description(str(fmus["TaskSpaceController"]))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["payload_estimation"].start in ("false", False)
    assert by_name["m_load_hat"].causality == "output" and by_name["m_load_hat"].unit == "kg"
    assert by_name["estimator_bandwidth"].unit == "rad/s"
    with FmuUnit(fmus["TaskSpaceController"], "bad") as unit:
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            unit.initialize(0.0, 1.0, {"payload_estimation": True, "m_load_hat_min": -1.0})
        assert "m_load_hat_min = -1 is below its minimum 0" in unit.errors()[-1], unit.errors()
    with FmuUnit(fmus["TaskSpaceController"], "bad") as unit:      # in bounds, but not a valid tuning
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            unit.initialize(0.0, 1.0, {"payload_estimation": True, "m_load_hat_min": 2.0})
        assert "need m_load_hat_min <= m_load_hat0 <= m_load_hat_max" in unit.errors()[-1], unit.errors()


# ---------------------------------------------------------------------------- robustness (issue 12, item 3)
def test_computed_torque_with_the_same_estimator_finds_the_payload():
    from study.experiments import computed_torque_with_estimate

    sc = computed_torque_with_estimate("exp2", "mass")
    r = simulate_direct(sc)
    dz = r["plant.p[3]"] - r["trajectory.p_ref[3]"]
    assert np.abs(dz[r["time"] >= 2.5]).max() < 2e-3          # against 286 mm without the estimate
    ctrl = sc.make_controller()
    assert ctrl.estimator.settings.bandwidth == sc.controller.omega


def test_the_estimating_controller_is_a_controller_value_of_every_scenario():
    """``controller=task-space-estimation`` (the comparison's fourth controller, a sweep grid value) is the
    controller of exp2-estimation: the scenario's feedforward, estimation on, no integral action."""
    for name in ("exp2", "exp2-integral", "exp2-estimation"):
        sc = build_scenario(name, "mass", {"controller": "task-space-estimation", "plant.m_load": 7.0})
        assert sc.controller == build_scenario("exp2-estimation", "mass", {"plant.m_load": 7.0}).controller
    exp1 = build_scenario("exp1", "mass", {"controller": "task-space-estimation"}).controller
    assert exp1.payload_estimation and not exp1.feedforward and not any(exp1.integral)
    both = build_scenario("exp2-integral", "mass", {"controller": "task-space-estimation",
                                                    "controller.integral[3]": True}).controller
    assert both.payload_estimation and both.integral == (False, False, True)


def test_worst_corner_of_the_sweep_task_space_with_estimate_beats_both_baselines():
    """30 kg with the nominal links 30 % too light: the worst case of every controller of the comparison's
    grid (``study.compare.grid_spec``, whose case overrides are used here). The estimating task-space
    controller deviates least (107 mm), then computed torque with the same estimator (119 mm), then the
    worst-case-tuned PID (138 mm); both estimating controllers end on the reference (< 1 um), the PID not."""
    from study.analysis import deviation
    from study.compare import grid_spec
    from study.experiments import computed_torque_with_estimate
    from arm_app.sweep_spec import expand_cases

    corner = {dict(c.values)["controller"]: dict(c.overrides) for c in expand_cases(grid_spec())
              if dict(c.values)["plant.m_load"] == 30.0 and dict(c.values)["inertia_error"] == -0.30}
    ts = build_scenario("exp2-integral", "mass", corner["task-space-estimation"])
    pid = build_scenario("exp2-integral", "mass", corner["joint-pid"])
    ct = computed_torque_with_estimate("exp2", "mass", corner["computed-torque"])
    assert ts.controller.payload_estimation and not any(ts.controller.integral)    # estimation instead of K_I
    assert ts.controller.nominal.m2 == pytest.approx(0.7 * 25.0, rel=1e-12)
    dev = {k: np.linalg.norm(deviation(simulate_direct(sc)), axis=1) for k, sc in (("ts", ts), ("ct", ct),
                                                                                    ("pid", pid))}
    assert 0.100 < dev["ts"].max() < dev["ct"].max() < dev["pid"].max() < 0.145
    assert dev["ts"].max() == pytest.approx(0.107, abs=1e-3) and dev["ct"].max() == pytest.approx(0.119, abs=1e-3)
    assert dev["ts"][-1] < 1e-6 and dev["ct"][-1] < 1e-6 and dev["pid"][-1] > 1e-3


POLE_TOL_ERROR = 5e-4     # with the links' model wrong the linearisation is no longer the designed one
POLE_CASES = {   # (the lift's start to hold, nominal-model overrides) -> tolerance on the predicted eigenvalues
    "exp2 end pose, exact model": ((0.8, 0.0, 0.6), {}, 1e-5),
    "exp2 start pose, exact model": ((0.8, 0.0, -0.4), {}, 1e-5),
    "near pose, exact model": ((0.5, 0.5, 0.3), {}, 1e-5),
    "exp2 end pose, lc3 +20 %": ((0.8, 0.0, 0.6), {"controller.nominal.lc3": 0.48}, POLE_TOL_ERROR),
}


@pytest.mark.parametrize("case", list(POLE_CASES))
def test_linearised_sampled_loop_has_the_predicted_poles(case):
    """The stability argument of docs/model.md, numerically: the one-step map of the sampled closed loop
    (plant, law, estimator) linearised by central differences at the end pose of the lift, with the
    20 kg estimated, has exactly the eigenvalues of the cascade: the designed loop per axis
    (eig(A_d + B_d K), ZOH double integrator), the estimator's 1 - kappa, the filters' exp(-lambda_f h)
    (6) and 0 for the open sample's 6 values. Agreement to 1e-5 (the gravity stiffness inside a sample)."""
    from fmu_controller.payload_estimator import PHI_FLOOR

    start, nominal, tol = POLE_CASES[case]
    sc = build_scenario("exp2-estimation", "mass", {"trajectory.lift.x0": start[0],
                                                    "trajectory.lift.y0": start[1],
                                                    "trajectory.lift.z0": start[2], **nominal})
    h, p_end = sc.h, tuple(sc.trajectory.evaluate(sc.t_end)[0])
    plant = ArmPlantCore(sc.plant, q0=ArmModel(sc.plant).inverse_kinematics(p_end, "up"))
    ctrl = sc.make_controller()
    ref = (p_end, (0.0,) * 3, (0.0,) * 3)

    def step(s=None):
        if s is not None:
            plant.x = tuple(s[:6])
            ctrl.set_state((0.0,) * 3 + tuple(s[6:]) + (h,))
        out = ctrl.output(plant.x[:3], plant.x[3:], *ref)
        ctrl.advance(h)
        plant.step(out.tau, h)
        return np.array(plant.x + ctrl.get_state()[3:16])

    for _ in range(4000):                      # converge at rest: m_hat -> 20 kg to 1e-13
        x0 = step()
    assert (abs(ctrl.estimator.m_hat - 20.0) < 1e-9 or nominal) and np.abs(step(x0) - x0).max() < 1e-11
    jac = np.empty((x0.size, x0.size))
    for i in range(x0.size):
        d = np.zeros(x0.size)
        d[i] = 1e-6 * max(1.0, abs(x0[i]))
        jac[:, i] = (step(x0 + d) - step(x0 - d)) / (2 * d[i])
    g = sc.controller.gains()
    loop = [z for gi in g for z in np.linalg.eigvals(np.array([[1.0, h], [0.0, 1.0]])
                                                     + np.array([[h * h / 2], [h]]) @ [[gi.g_pos, gi.g_vel]])]
    phi2, s = float(np.dot(ctrl.estimator.Phi, ctrl.estimator.Phi)), ctrl.estimator.settings
    estimator = 1.0 + math.expm1(-s.bandwidth * h) * phi2 / (phi2 + PHI_FLOOR ** 2)
    predicted = loop + [estimator] + [math.exp(-s.regressor_bandwidth * h)] * 6 + [0.0] * 6
    measured = list(np.linalg.eigvals(jac))
    assert max(abs(m) for m in measured) < 1.0                              # stable, with or without the error
    for z in predicted:                       # match each predicted eigenvalue to its nearest measured one
        k = int(np.argmin([abs(m - z) for m in measured]))
        assert abs(measured.pop(k) - z) < tol, (z, measured)
    assert estimator == pytest.approx(math.exp(-10.0 * h), abs=1e-5)      # lambda_m = sqrt(-g_pos) = 10 rad/s


def test_continuous_tools_refuse_the_estimator_instead_of_ignoring_it():
    from study.analysis import linearised_poles
    from arm_app.direct import simulate_continuous

    sc = build_scenario("exp2-estimation", "mass", {"t_end": 0.1})
    with pytest.raises(InvalidParameterError, match=r"continuous poles do not model the payload estimator"):
        linearised_poles(sc)
    with pytest.raises(NotImplementedError, match=r"continuous reference has no payload estimator"):
        simulate_continuous(sc)


# ---------------------------------------------------------------------------- the torque the plant applied
def _digest(result) -> str:
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(np.stack([result[n] for n in result.dtype.names])).tobytes()
                          ).hexdigest()[:16]


# sha256 (first 16 hex digits) of every column of simulate_direct's result, computed before the estimator
# was given the applied torque of a delayed (Jacobi) sample: the zero-delay loop is the same to the bit
ZERO_DELAY_DIGESTS = {
    ("exp2-estimation", None): "4d167b4ead6154e9",
    ("exp2", None): "575d635b00b9dacc",
    ("exp2-integral", None): "793903887ede5cc2",
    ("exp2", "joint-pid"): "20c7463d1ae8de66",
    ("exp2", "computed-torque"): "eab26ab378203cbc",
}


@pytest.mark.parametrize("name, controller", list(ZERO_DELAY_DIGESTS))
def test_zero_delay_loop_is_the_same_to_the_bit(name, controller):
    sc = build_scenario(name, "mass", {} if controller is None else {"controller": controller})
    assert _digest(simulate_direct(sc)) == ZERO_DELAY_DIGESTS[name, controller]


def test_jacobi_estimator_closes_its_samples_with_the_controllers_own_command(fmus):
    """Through the FMUs in Jacobi the plant holds the output of the previous inputs, but the estimator closes each
    sample with the controller's own command of the step (the law at the inputs set at doStep: an FMU cannot see
    what its outputs were used for). The estimate is biased while the lift accelerates: within 1 % of 20 kg only
    from 2.099 s (0.462 s with zero delay), and the lift's deviation after 2.5 s is 0.104 mm, 8.4 times that of the
    same loop with the payload known exactly (0.0124 mm, the one sample of loop delay)."""
    from cosim.master import CoSimulation
    from arm_app.systems import RECORD, scenario_system

    sc = build_scenario("exp2-estimation", "mass")
    r = CoSimulation(scenario_system(sc), sc.h, "jacobi", record=[*RECORD, "controller.m_load_hat"]).run(sc.t_end)
    t, m = r["time"], r["controller.m_load_hat"]
    outside = np.nonzero(np.abs(m - 20.0) > 0.2)[0]
    assert 2.0 < t[outside[-1] + 1] < 2.2 and abs(m[-1] - 20.0) < 1e-6
    dz = np.abs(r["plant.p[3]"] - r["trajectory.p_ref[3]"])
    exact = simulate_direct(build_scenario("exp2-estimation", "mass", {"controller.payload_estimation": False,
                                                                       "controller.nominal.m_load": 20.0}), delay=True)
    dz_exact = np.abs(exact["plant.p[3]"] - exact["trajectory.p_ref[3]"])
    after = t >= 2.5 - 1e-12
    assert 8.0 < dz[after].max() / dz_exact[after].max() < 9.0
    assert 1.0e-4 < dz[after].max() < 1.1e-4 and dz[-1] < 1e-9
    direct = simulate_direct(sc, delay=True)
    assert _digest(direct) == _digest(r[list(direct.dtype.names)])


def test_core_estimator_uses_the_torque_given_to_advance():
    """The same output, advanced with another applied torque, gives another estimate (and with its own
    torque, the estimate of a plain advance, to the bit)."""
    sc = build_scenario("exp2-estimation", "mass")
    a, b, c = (sc.make_controller() for _ in range(3))
    x = sc.q0
    refs = sc.trajectory.evaluate(0.0)
    for core in (a, b, c):
        core.output(x, (0.0, 0.0, 0.0), *refs)
    a.advance(sc.h)
    b.advance(sc.h, a.last.tau)
    c.advance(sc.h, tuple(t + 10.0 for t in a.last.tau))
    a.output(x, (0.0, 0.0, 0.0), *refs), b.output(x, (0.0, 0.0, 0.0), *refs), c.output(x, (0.0, 0.0, 0.0), *refs)
    a.advance(sc.h), b.advance(sc.h), c.advance(sc.h)
    assert a.get_state() == b.get_state()
    assert abs(c.estimator.m_hat - a.estimator.m_hat) > 1e-3


# ---------------------------------------------------------------------------- a payload with a centre of mass
IV_COM = {"controller.estimator": "iv", "controller.estimate_com": True}


def test_regressor_columns_are_the_models_of_unit_payload_parameters():
    """The mass column is a unit point mass at the tip (ArmModel with m_load = 1 minus without); the first
    moments' columns are the derivatives of ArmModel along m c (exact: the coefficients are linear)."""
    from fmu_controller.payload_estimator import momentum_terms, parameter_columns

    nominal = ArmParams()
    m_col, sx_col, sz_col = parameter_columns(nominal, ("m", "s_x", "s_z"))
    bare = ArmModel(nominal)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = (rng.uniform(-1, 1), rng.uniform(-1, 1.5), rng.uniform(-2.5, -0.3))
        qd = rng.normal(size=3)
        for col, com in ((m_col, None), (sx_col, (1.0, 0.0, 0.0)), (sz_col, (0.0, 0.0, 1.0))):
            if com is None:
                hi, lo, scale = ArmModel(replace(nominal, m_load=1.0)), bare, 1.0
            else:   # d/ds at s = 0 with m = 1: the central difference of a quadratic in c is exact to rounding
                eps = 1e-4
                hi = ArmModel(replace(nominal, m_load=1.0, load_com=tuple(eps * c for c in com)))
                lo = ArmModel(replace(nominal, m_load=1.0, load_com=tuple(-eps * c for c in com)))
                scale = 1.0 / (2 * eps)
            for name, args in (("mass_matrix", (q,)), ("gravity", (q,)), ("coriolis", (q, qd))):
                want = (getattr(hi, name)(*args) - getattr(lo, name)(*args)) * scale
                np.testing.assert_allclose(getattr(col, name)(*args), want, atol=1e-7)
        # momentum_terms: pi = M qd, beta = 1/2 qd^T dM/dq qd - g - V qd
        arm = ArmModel(replace(nominal, friction=(1.0, 2.0, 3.0)))
        S = arm.shape(*q)
        pi, beta, grav = momentum_terms(arm, q[1], q[2], *qd, S)
        np.testing.assert_allclose(pi, arm.mass_matrix(q) @ qd, rtol=1e-14, atol=1e-12)
        dT = 0.5 * np.einsum("ijk,i,j->k", arm.mass_matrix_derivatives(q), qd, qd)
        np.testing.assert_allclose(beta, dT - arm.gravity(q) - arm.friction_torque(qd), rtol=1e-13, atol=1e-11)
        np.testing.assert_allclose(grav, arm.gravity(q), rtol=0, atol=1e-12)


def test_what_gravity_identifies_at_exp2s_end_pose():
    """Link 2 vertical and link 3 horizontal: the gravity torque of a unit mass is l3 times that of a unit
    first moment along the link, and a first moment normal to it has none: at rest only m l3 + m c_x is seen."""
    from fmu_controller.payload_estimator import parameter_columns

    sc = build_scenario("exp2", "mass")
    model = ArmModel(sc.plant)
    q_end = model.inverse_kinematics(sc.trajectory.evaluate(sc.t_end)[0], elbow="up")
    m_col, sx_col, sz_col = parameter_columns(sc.plant, ("m", "s_x", "s_z"))
    np.testing.assert_allclose(m_col.gravity(q_end), sc.plant.l3 * sx_col.gravity(q_end), atol=1e-12)
    np.testing.assert_allclose(sz_col.gravity(q_end), 0.0, atol=1e-12)
    assert abs(sx_col.gravity(q_end)[2]) > 9.8


@pytest.mark.parametrize("com", [(0.1, 0.0, 0.0), (0.1, 0.0, 0.05)])
def test_offset_payload_is_identified_on_exp2(com):
    """20 kg with its centre of mass 0.1 m beyond the tip along link 3 (and 5 cm off it): by 2.5 s the mass
    is within 2 % and the centre of mass within 5 mm, and the final tracking error is < 0.1 mm; the mass-only
    estimators read the moment as a heavier mass at the tip instead."""
    sc = build_scenario("exp2-estimation", "mass", {"plant.load_com": com, **IV_COM})
    t, m, c, e = run_estimating(sc)
    after = t >= 2.5 - 1e-12
    assert np.abs(m[after] - 20.0).max() < 0.4
    assert np.abs(c[after] - np.array(com)).max() < 5e-3
    assert e[-1] < 1e-4
    _, m_tip, _, _ = run_estimating(build_scenario("exp2-estimation", "mass", {"plant.load_com": com}))
    assert abs(m_tip[-1] - 20.0 * (0.8 + com[0]) / 0.8) < 0.1     # the moment about the elbow, as a tip mass


def test_iv_mass_only_finds_the_tip_mass_and_estimation_with_moments_finds_no_offset():
    t, m, c, e = run_estimating(build_scenario("exp2-estimation", "mass", {"controller.estimator": "iv"}))
    assert np.abs(m[t >= 0.1] - 20.0).max() < 0.2 and e[-1] < 1e-6
    t, m, c, e = run_estimating(build_scenario("exp2-estimation", "mass", IV_COM))
    assert np.abs(m[t >= 0.5] - 20.0).max() < 0.2 and np.abs(c[t >= 0.5]).max() < 2e-3 and e[-1] < 1e-6


def test_estimator_choice_is_checked():
    with pytest.raises(InvalidParameterError, match=r"estimator must be one of \('gradient', 'iv'\), got 'rls'"):
        ControllerConfig(payload_estimation=True, estimator_kind="rls")
    with pytest.raises(InvalidParameterError, match=r"estimate_com = true needs estimator = 'iv'"):
        ControllerConfig(payload_estimation=True, estimate_com=True)


# ---------------------------------------------------------------------------- beyond the torque limit
HEAVY = {"plant.m_load": 40.0, "controller.limit_scaling": True}


def test_limit_scale_keeps_the_direction_and_the_limits():
    from fmu_common.xp import MATH
    from fmu_controller.torque_limit import limit_scale

    rng = np.random.default_rng(5)
    lim = (500.0, 400.0, 300.0)
    for _ in range(200):
        b = tuple(rng.uniform(-350, 350, 3) * (1.0, 1.0, 0.8))
        t = tuple(np.array(b) + rng.normal(scale=600, size=3))
        out, s, limited = limit_scale(MATH, t, b, lim)
        assert 0.0 <= s <= 1.0 and not limited
        assert all(abs(x) <= m * (1 + 1e-12) for x, m in zip(out, lim))
        np.testing.assert_allclose(np.subtract(out, b), s * np.subtract(t, b), rtol=1e-12, atol=1e-9)
        assert s == 1.0 or max(abs(x) / m for x, m in zip(out, lim)) > 1 - 1e-9    # the largest feasible s
    out, s, limited = limit_scale(MATH, (0.0, 900.0, 0.0), (0.0, 517.0, 10.0), lim)
    assert limited and s == 0.0 and out == (0.0, 517.0, 10.0)


def test_beyond_the_limit_the_clipped_law_falls_to_a_singular_pose_and_the_scaled_law_holds():
    from fmu_common.errors import SingularPoseError

    with pytest.raises(SingularPoseError, match="singular pose"):
        simulate_direct(build_scenario("exp2-estimation", "mass", {"plant.m_load": 40.0}))
    sc = build_scenario("exp2-estimation", "mass", HEAVY)
    t, m, _, e = run_estimating(sc)
    assert t[-1] == sc.t_end and abs(m[-1] - 40.0) < 0.01 and e[-1] < 1e-6 and e.max() < 0.8


def test_heavy_payload_completes_through_both_masters_and_says_so_once(fmus, caplog):
    from cosim.master import CoSimulation
    from arm_app.systems import RECORD, scenario_system

    sc = build_scenario("exp2-estimation", "mass", HEAVY)
    for algorithm, delay in (("gauss-seidel", False), ("jacobi", True)):
        r = CoSimulation(scenario_system(sc), sc.h, algorithm, record=RECORD).run(sc.t_end)
        direct = simulate_direct(sc, delay=delay)
        assert r["time"][-1] == sc.t_end
        assert _digest(direct) == _digest(r[list(direct.dtype.names)]), algorithm
    caplog.clear()      # (the FMUs above ran in this process: each said it once)
    with caplog.at_level("WARNING", logger="fmu_controller"):
        direct = simulate_direct(sc)
    said = [rec.getMessage() for rec in caplog.records if rec.name == "fmu_controller"]
    assert len(said) == 1 and "beyond tau_max = (500, 500, 500) N m" in said[0]
    unit = _controller_unit(fmus, sc, "heavy")
    try:
        flags = []
        names = [f"{k}[{i}]" for k in ("q", "qd") for i in (1, 2, 3)]
        refs = [f"{k}[{i}]" for k in ("p_ref", "v_ref", "a_ref") for i in (1, 2, 3)]
        for n in range(sc.n_steps):
            unit.set({**{k: direct[f"plant.{k}"][n] for k in names}, **{k: direct[f"trajectory.{k}"][n] for k in refs}})
            tau = unit.get(["tau[1]", "tau[2]", "tau[3]", "torque_limited"])
            assert tau[:3] == [direct[f"controller.tau[{i}]"][n] for i in (1, 2, 3)]
            flags.append(tau[3])
            unit.step(n * sc.h, sc.h)
        warned = [msg for status, _, msg in unit.messages if status == "warning"]
        assert len(warned) == 1 and "the task needs tau = (" in warned[0] and "holding the arm at q = (" in warned[0]
        assert any(flags[:2000]) and not any(flags[-500:])
    finally:
        unit.close()
