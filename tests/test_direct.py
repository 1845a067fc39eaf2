"""Direct simulation: integrators, the paper's figures of merit, the command line and its CSV."""
import re
from dataclasses import replace

import numpy as np
import pytest

from cosim.__main__ import main
from arm_app.direct import simulate_continuous, simulate_direct
from arm_app.wiring import COLUMNS
from cosim.results import read_csv
from study.analysis import exp1_metrics, exp2_metrics, linearised_poles
from arm_app.scenarios import build_scenario
from fmu_plant.arm import InvalidParameterError


@pytest.fixture(scope="module")
def runs():
    out = {}
    for key, payload, ov in (("exp1", "mass", {}), ("exp2", "mass", {}), ("exp2", "weight", {}),
                             ("exp2-integral", "weight", {}), ("exp2-integral", "mass", {}),
                             ("exp2-integral", "mass", {"controller.K_I[3]": None})):
        sc = build_scenario(key, payload, ov)
        out[(key, payload, bool(ov))] = (sc, simulate_direct(sc))
    return out


def tip_error(a, b):
    return max(np.abs(a[f"plant.p[{i}]"] - b[f"plant.p[{i}]"]).max() for i in (1, 2, 3))


def test_rk4_agrees_with_solve_ivp_reference():
    sc = build_scenario("exp2-integral", "mass", {"t_end": 1.0})
    rk4 = simulate_direct(sc)
    ref = simulate_direct(replace(sc, integrator="solve_ivp"))
    assert tip_error(rk4, ref) < 1e-9
    tau = max(np.abs(rk4[f"controller.tau[{i}]"] - ref[f"controller.tau[{i}]"]).max() for i in (1, 2, 3))
    assert tau < 1e-6


def test_time_is_an_integer_step_count():
    sc = build_scenario("exp1", "mass", {"h": 0.0007, "t_end": 0.7})
    r = simulate_direct(sc)
    assert r.dtype.names == tuple(COLUMNS)
    assert np.array_equal(r["time"], np.arange(1001) * 0.0007)


def test_exp1_matches_paper_bands(runs):
    sc, r = runs[("exp1", "mass", False)]
    m = exp1_metrics(sc, r)
    y, z = m["corner_peak_mm"][1], m["corner_peak_mm"][2]
    assert 10.0 < y < 25.0 and 10.0 < z < 25.0
    assert max(m["away_max_mm"]) <= 2.0
    for c in m["corners"][1:4]:     # every corner of the square excites both y and z
        assert 10.0 < c["peak_mm"][1] < 25.0 and 10.0 < c["peak_mm"][2] < 25.0


@pytest.mark.parametrize("payload", ["mass", "weight"])
def test_exp2_without_integral_matches_paper_bands(runs, payload):
    sc, r = runs[("exp2", payload, False)]
    m = exp2_metrics(sc, r)
    assert 250.0 < -m["z_dev_end_mm"] < 320.0   # the paper: 300 mm
    assert m["tau2_max_first_acc"] > 500.0        # the paper: tau2 saturates


def test_exp2_integral_weight_removes_the_offset(runs):
    sc, r = runs[("exp2-integral", "weight", False)]
    assert exp2_metrics(sc, r)["z_dev_max_after_mm"] < 2.0


def test_exp2_integral_mass_is_weakly_damped_and_the_rule_is_not(runs):
    sc, r = runs[("exp2-integral", "mass", False)]
    assert exp2_metrics(sc, r)["z_dev_max_after_mm"] > 20.0   # still oscillating at t = 4 s
    rep = linearised_poles(sc)
    assert rep.gamma[2, 2] == pytest.approx(0.25, abs=1e-9)   # (1/0.15) / (1/0.15 + 20) at the end pose
    assert 0.0 < rep.zeta_min < 0.01
    # the simplified 3rd-order z-axis model s^3 + G|g2| s^2 + G|g1| s + G|K_I| gives the same slow pair
    slow = rep.poles[np.argmin(np.abs(rep.poles.real))]
    assert np.min(np.abs(rep.axis_poles - slow)) < 1e-6
    sc_rule, r_rule = runs[("exp2-integral", "mass", True)]
    rep_rule = linearised_poles(sc_rule)
    assert rep_rule.zeta_min > 0.15
    assert abs(exp2_metrics(sc_rule, r_rule)["z_dev_end_mm"]) < 5.0


@pytest.mark.parametrize("kind", ["task-space", "joint-pid", "computed-torque"])
def test_poles_for_every_controller(kind, capsys):
    """The pole analysis linearises the closed loop of whichever controller the scenario has."""
    sc = build_scenario("exp2", "weight", {"controller": kind})
    rep = linearised_poles(sc)
    n_int = sum(sc.make_controller().integrating)
    assert rep.poles.size == 6 + n_int
    assert rep.poles.real.max() < 0.0                     # every loop is stable at the end pose
    if kind == "joint-pid":   # integral action on every joint: the equilibrium is the reference itself
        np.testing.assert_allclose(sc.make_controller().model.tip_position(rep.q_eq), (0.8, 0.0, 1.6), atol=1e-9)
    assert rep.axis_poles.size == (2 if kind == "task-space" else 0)
    assert main(["poles", "exp2", "--set", f"controller={kind}"]) == 0
    assert "zeta =" in capsys.readouterr().out


def test_continuous_loop_runs_every_controller():
    """The one right-hand side serves the joint baselines too; the sampled loop approaches it."""
    sc = build_scenario("exp2", "mass", {"controller": "computed-torque", "t_end": 0.5})
    d = simulate_direct(sc)
    c = simulate_continuous(sc, max_step=1e-3)
    err = max(np.abs(d[f"plant.p[{i}]"] - c[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
    assert 1e-8 < err < 1e-3      # an O(h) band, as for the task-space controller


def test_cli_run_writes_csv(tmp_path):
    assert main(["run", "exp2", "--master", "direct", "--payload", "weight", "--out", str(tmp_path),
                 "--set", "t_end=0.5", "--set", "plant.m_load=10"]) == 0
    r = read_csv(tmp_path / "exp2.csv")
    assert r.dtype.names == tuple(COLUMNS)
    ref = simulate_direct(build_scenario("exp2", "weight", {"t_end": 0.5, "plant.m_load": 10.0}))
    for name in COLUMNS:
        np.testing.assert_array_equal(r[name], ref[name])


@pytest.mark.parametrize("setting, match", [
    ("plant.mass2=3", r"unknown parameter 'plant\.mass2'"),
    ("controller.K_I[3]=350", r"K_I\[3\] = 350\.0 is not stable"),
    ("plant.m2=-3", r"m2 must be > 0, got -3\.0"),
    ("plant.I2[4]=1", r"index \[4\] of plant\.I2 is out of range 1\.\.3"),
    ("h=0.0003", r"t_end = 4\.0 is not a whole number of steps h = 0\.0003"),
    ("trajectory.lift.x0=3.0", r"p = \(3\.0, 0\.0, 0\.6\) is at distance 3\.00666 m from the shoulder"),
])
def test_cli_errors_name_the_parameter(setting, match, capsys):
    assert main(["run", "exp2", "--out", "/nonexistent", "--set", setting]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err


def test_overrides_reach_every_instance():
    sc = build_scenario("exp2-integral", "weight",
                        {"plant.I3[1]": 0.1, "controller.nominal.m3": 21.0, "controller.K_I[3]": -200.0,
                         "trajectory.lift.accel": 5.0, "plant.q0[1]": 0.1, "substeps": 2, "elbow": "down"})
    assert sc.plant.I3[0] == 0.1 and sc.controller.nominal.m3 == 21.0
    assert sc.controller.gains()[2].K_I == -200.0 and sc.trajectory.accel == 5.0
    assert sc.q0[0] == 0.1 and sc.substeps == 2 and sc.q0[2] > 0
    with pytest.raises(InvalidParameterError, match=r"substeps must be an integer in \[1, 1000\], got 0"):
        build_scenario("exp1", "mass", {"substeps": 0})
    with pytest.raises(InvalidParameterError, match=r"h must be > 0 and finite, got 0\.0"):
        build_scenario("exp1", "mass", {"h": 0.0})
