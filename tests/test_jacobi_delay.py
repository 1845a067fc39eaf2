"""The Jacobi master's one-step delay on the lift (study.jacobi_delay): the tip's z error after 2.5 s is the
delay's, not the estimator's, and only a controller that had both its state and its reference one step ahead
would remove it."""
import numpy as np
import pytest

from arm_app.direct import simulate_direct
from study.jacobi_delay import delayed_loop, dz_after, lift, variant


@pytest.fixture(scope="module")
def runs():
    sc = lift(1e-3)
    return sc, {v: variant(sc, v) for v in ("zero delay", "jacobi", "predicted state", "reference preview", "both")}


def test_the_analysis_loop_without_compensation_is_the_jacobi_loop_to_the_bit(runs):
    sc, r = runs
    assert np.array_equal(delayed_loop(sc), r["jacobi"])
    d = simulate_direct(sc, delay=True)
    assert np.array_equal(r["jacobi"], np.abs(d["plant.p[3]"] - d["trajectory.p_ref[3]"]))


def test_with_the_payload_known_the_jacobi_error_after_the_lift_stays_and_scales_with_h(runs):
    sc, r = runs
    after = {v: dz_after(sc, dz) for v, dz in r.items()}
    assert after["zero delay"] < 1e-4                          # mm
    assert 0.012 < after["jacobi"] < 0.013
    half = lift(5e-4)
    ratio = dz_after(half, variant(half, "jacobi")) / after["jacobi"]
    assert 0.5 < ratio < 0.53, ratio                            # O(h)
    # neither the state predicted nor the reference one step ahead alone removes it
    assert after["predicted state"] > 1e-2 and after["reference preview"] > 1e-2
    # both together are the zero-delay loop, to the bit
    assert np.array_equal(r["both"], r["zero delay"]) and after["both"] < 1e-3


def test_the_feedforward_one_step_ahead_removes_the_delay_from_the_lift(runs):
    sc, r = runs
    lead = variant(sc, "jacobi, a_lead = h")
    assert dz_after(sc, lead) < 3e-4 < 1e-2 < dz_after(sc, r["jacobi"])      # mm
    assert dz_after(lift(5e-4), variant(lift(5e-4), "jacobi, a_lead = h")) < 1.5e-4


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_through_the_fmus_in_jacobi_with_a_lead_h_the_estimate_and_the_tip_meet_their_targets(fmus, algorithm):
    """exp2-estimation with trajectory.lift.a_lead = h: in Gauss-Seidel (no delay to compensate) the lead costs
    accuracy; in Jacobi it does not help, since the estimator closes its samples with the controller's own command,
    not the delayed torque the plant held: m̂ is within 1 % of 20 kg only from 2.053 s and |dz| is 0.107 mm after
    2.5 s (0.104 mm without the lead). Each run is the direct simulation to the bit."""
    from cosim.master import CoSimulation
    from arm_app.scenarios import build_scenario
    from arm_app.systems import RECORD, scenario_system

    sc = build_scenario("exp2-estimation", "mass", {"trajectory.lift.a_lead": 1e-3})
    run = CoSimulation(scenario_system(sc, fmus), sc.h, algorithm, record=[*RECORD, "controller.m_load_hat"]).run(
        sc.t_end)
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    for name in direct.dtype.names:
        assert np.array_equal(run[name], direct[name]), name
    t, m = run["time"], run["controller.m_load_hat"]
    outside = np.nonzero(np.abs(m - 20.0) > 0.2)[0]
    dz = np.abs(run["plant.p[3]"] - run["trajectory.p_ref[3]"])[t >= 2.5 - 1e-12].max() * 1e3
    if algorithm == "jacobi":
        assert 2.0 < t[outside[-1] + 1] < 2.1
        assert 0.1 < dz < 0.11, dz
    else:
        assert t[outside[-1] + 1] <= 0.6
        assert 1e-2 < dz < 1.4e-2, dz
