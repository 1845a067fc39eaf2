"""The batched direct simulation: each case equals the scalar one, failures are per case."""
from dataclasses import replace

import numpy as np
import pytest

from arm_app.batch import simulate_batch
from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_plant.arm import ArmBatch, ArmModel, ArmParams, InvalidParameterError, SingularPoseError


def varied_cases(name: str, t_end: float, n: int = 20, seed: int = 3) -> list:
    """``n`` cases that differ in payload, load model, nominal model, gains, integral action, limits."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        err = rng.uniform(0.7, 1.3)
        ov = {"t_end": t_end, "plant.m_load": float(rng.uniform(0.0, 30.0)),
              "controller.nominal.m2": 25.0 * err, "controller.nominal.m3": 20.0 * rng.uniform(0.7, 1.3),
              "controller.nominal.I1": 3.0 * err, "controller.dx_max[3]": float(rng.uniform(0.005, 0.02)),
              "controller.u_max[2]": float(rng.uniform(0.5, 2.0)), "plant.friction[2]": float(rng.uniform(0, 5)),
              "plant.q0[1]": float(rng.uniform(-0.02, 0.02))}
        if i % 3 == 0:
            ov["controller.integral[3]"] = True
            ov["controller.K_I[3]"] = None if i % 2 else -float(rng.uniform(100.0, 400.0))
        if i % 4 == 1:
            ov["plant.tau_max[2]"] = 350.0                    # the plant saturates
        if i % 5 == 2:
            ov["controller.anti_windup"] = False
            ov["controller.tau_max[2]"] = 300.0
        if i % 7 == 3:
            ov["controller.zeta_min"] = 1.0
        cases.append(build_scenario(name, "mass" if i % 2 else "weight", ov))
    return cases


def series(result):
    dev = np.column_stack([result[f"plant.p[{i}]"] - result[f"trajectory.p_ref[{i}]"] for i in (1, 2, 3)])
    tau = np.column_stack([result[f"controller.tau[{i}]"] for i in (1, 2, 3)])
    return dev, tau


@pytest.mark.parametrize("name, t_end", [("exp1", 2.0), ("exp2-integral", 2.5)])
def test_every_case_equals_the_scalar_simulation(name, t_end):
    """Series and figures of merit of each case equal simulate_direct's to 1e-12 m; a case the scalar
    simulation stops on (a heavy payload drops the arm onto its waist axis in exp1) fails at that sample."""
    cases = varied_cases(name, t_end)
    batch = simulate_batch(cases, every=1)
    np.testing.assert_array_equal(batch.t, np.arange(cases[0].n_steps + 1) * cases[0].h)
    spread = []
    for i, sc in enumerate(cases):
        if batch.failed[i]:
            with pytest.raises(SingularPoseError, match=r"J is singular"):
                simulate_direct(sc)
            n = int(round(batch.t_failed[i] / sc.h))
            assert batch.reason[i] == f"singular pose (r or |sin q3| below singular_tol) at t = {n * sc.h:.6g} s"
            sc = replace(sc, t_end=(n - 1) * sc.h)       # the samples before the failing one
            assert np.isnan(batch.dev[i, n:]).all()
        dev, tau = series(simulate_direct(sc))
        k = len(dev)
        np.testing.assert_allclose(batch.dev[i, :k], dev, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.tau[i, :k], tau, rtol=0, atol=1e-9 * max(1.0, np.abs(tau).max()))
        # the figures of merit are those of the series
        np.testing.assert_allclose(batch.dev_max[i], np.abs(dev).max(axis=0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.dev_final[i], np.nan if batch.failed[i] else dev[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.tau_peak[i], np.abs(tau).max(axis=0), rtol=1e-12)
        sat = np.any(np.abs(tau) > np.array(sc.plant.tau_max), axis=1)
        np.testing.assert_array_equal(batch.plant_saturated[i, :k], sat)
        assert batch.saturation_time[i] == pytest.approx(sat.sum() * sc.h, abs=1e-12)
        spread.append(np.abs(dev).max())
    assert batch.failed.sum() < len(cases) // 4   # most cases run to the end
    assert max(spread) > 2 * min(spread)          # the cases really differ
    assert batch.saturation_time.max() > 0.0      # and some saturate


def test_settling_time_from_the_series():
    cases = varied_cases("exp2-integral", 4.0, n=6)
    band = 5e-3
    batch = simulate_batch(cases, every=1, settle_band=band)
    for i in range(len(cases)):
        outside = np.abs(batch.dev[i]).max(axis=1) > band
        if outside[-1] or batch.failed[i]:
            assert np.isnan(batch.settling_time[i])
        else:
            last = np.flatnonzero(outside)
            want = batch.t[last[-1] + 1] if last.size else 0.0
            assert batch.settling_time[i] == pytest.approx(want, abs=1e-12)
    assert np.isfinite(batch.settling_time).any() and np.isnan(batch.settling_time).any()


def test_a_singular_case_is_flagged_and_the_others_complete():
    cases = varied_cases("exp2", 0.3, n=3)
    straight = build_scenario("exp2", "mass", {"t_end": 0.3, "plant.q0[3]": 0.0})   # elbow straight
    with pytest.raises(SingularPoseError, match=r"elbow straight or folded"):
        simulate_direct(straight)
    batch = simulate_batch([cases[0], straight, cases[1], cases[2]], every=10)
    np.testing.assert_array_equal(batch.failed, [False, True, False, False])
    assert batch.reason[1] == "singular pose (r or |sin q3| below singular_tol) at t = 0 s"
    assert batch.t_failed[1] == 0.0 and np.isnan(batch.t_failed[[0, 2, 3]]).all()
    assert np.isnan(batch.dev[1]).all() and np.isnan(batch.settling_time[1])
    for k, sc in ((0, cases[0]), (2, cases[1]), (3, cases[2])):
        dev, _ = series(simulate_direct(sc))
        np.testing.assert_allclose(batch.dev[k], dev[::10][: batch.t.size - 1].tolist() + [dev[-1]], atol=1e-12)


def test_a_diverging_case_is_flagged_when_its_state_stops_being_finite():
    """A nominal model 1e6 times too light commands torques that throw the arm off (no saturation)."""
    wild = build_scenario("exp2", "mass", {"t_end": 1.0, "controller.nominal.m3": 2e-5, "controller.nominal.m2": 2e-5,
                                           "controller.nominal.I1": 1e-6, "plant.tau_max[1]": 1e300,
                                           "plant.tau_max[2]": 1e300, "plant.tau_max[3]": 1e300})
    fine = build_scenario("exp2", "mass", {"t_end": 1.0})
    batch = simulate_batch([wild, fine])
    assert batch.failed.tolist() == [True, False]
    assert batch.reason[0].startswith(("singular pose", "non-finite torque", "plant state diverged"))
    assert 0.0 <= batch.t_failed[0] <= 1.0
    dev, _ = series(simulate_direct(fine))
    np.testing.assert_allclose(batch.dev_max[1], np.abs(dev).max(axis=0), atol=1e-12)


@pytest.mark.parametrize("other, match", [
    ({"controller": "joint-pid"}, r"case 1: simulate_batch runs the task-space controller, not 'joint-pid'"),
    ({"controller.payload_estimation": True}, r"case 1: simulate_batch has no payload estimator"),
    ({"h": 5e-4}, r"needs one h for every case: case 0 has 0\.001, case 1 has 0\.0005"),
    ({"trajectory.square.speed": 0.2}, r"needs one trajectory for every case"),
    ({"controller.feedforward": True}, r"needs one controller\.feedforward"),
    ({"integrator": "solve_ivp"}, r"case 1: simulate_batch integrates with rk4, not 'solve_ivp'"),
])
def test_cases_that_cannot_share_a_batch_are_named(other, match):
    base = build_scenario("exp1", "mass", {"t_end": 0.1})
    with pytest.raises(InvalidParameterError, match=match):
        simulate_batch([base, build_scenario("exp1", "mass", {"t_end": 0.1, **other})])
    with pytest.raises(InvalidParameterError, match=r"every must be an integer >= 1 or None, got 0"):
        simulate_batch([base], every=0)


def test_a_scenario_with_timed_events_is_not_batched_and_its_sweep_case_is_the_direct_run():
    from dataclasses import replace

    from arm_app.batch import batch_refusal
    from arm_app.direct import simulate_direct
    from arm_app.sweep_spec import expand_cases, spec_from_dict
    from arm_app.sweep_worker import batched_backend, direct_backend

    sc = build_scenario("exp2-pick-place", "mass", {"t_end": 0.8, "controller.payload_estimation": False})
    assert batch_refusal(sc) == "simulate_batch applies no timed events (3 in scenario exp2-pick-place)"
    assert batch_refusal(replace(sc, events=())) == ""
    with pytest.raises(InvalidParameterError, match=r"case 0: simulate_batch applies no timed events"):
        simulate_batch([sc])
    spec = spec_from_dict({"scenario": "exp2-pick-place", "set": {"t_end": 0.8, "controller.payload_estimation":
                                                                  False}, "vary": {"plant.m_load": {"grid": [20.0]}}})
    (case,) = expand_cases(spec)
    (batched,), (direct,) = batched_backend(spec, [case], None), direct_backend(spec, [case], None)
    assert not batched.failed
    got, want = batched.metrics.columns(), direct.metrics.columns()
    assert all(np.array_equal(got[k], want[k], equal_nan=True) for k in want)
    r = simulate_direct(sc)                 # the gripper's events applied: not the lift without them
    assert direct.metrics.max_dev[2] == np.abs(r["plant.p[3]"] - r["trajectory.p_ref[3]"]).max()
    r0 = simulate_direct(replace(sc, events=()))
    assert direct.metrics.max_dev[2] != np.abs(r0["plant.p[3]"] - r0["trajectory.p_ref[3]"]).max()


def test_arm_batch_equals_arm_model_per_case():
    params = [ArmParams(m_load=m, load_model=lm, lc3=0.35, friction=(1.0, 0.5, 0.2))
              for m, lm in ((0.0, "mass"), (12.0, "weight"), (25.0, "mass"))]
    batch = ArmBatch(params)
    rng = np.random.default_rng(4)
    q, w, t = rng.uniform(-2, 2, (3, 3)), rng.uniform(-2, 2, (3, 3)), rng.uniform(-100, 100, (3, 3))
    got = np.array(batch.joint_acceleration(*q, *w, *t))
    kin = np.array(batch.kinematics(batch.shape(*q), *w))
    for i, p in enumerate(params):
        arm = ArmModel(p)
        np.testing.assert_allclose(got[:, i], arm.joint_acceleration(*q[:, i], *w[:, i], *t[:, i]), rtol=1e-15)
        np.testing.assert_allclose(kin[:, i], arm.kinematics(arm.shape(*q[:, i]), *w[:, i]),
                                   rtol=1e-15, atol=1e-15)
    with pytest.raises(InvalidParameterError, match=r"a batch needs at least one parameter set"):
        ArmBatch([])
