"""The joint-space baselines (PID without a model, computed torque) and their FMU."""
import math
import re

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim.__main__ import main
from arm_app.direct import simulate_direct
from cosim.results import read_csv
from cosim.fmu import FMICallException, FmuUnit
from arm_app.scenarios import build_scenario
from arm_app.systems import export_ssp, simulate_fmus, simulate_ssp
from fmu_controller.joint_controller import WORKSPACE, JointControllerConfig, JointControllerCore, tune_pid
from fmu_plant.arm import (ArmModel, ArmParams, InvalidParameterError, SingularPoseError,
                           UnreachablePoseError)


def test_pid_is_tuned_on_the_largest_inertia_of_the_workspace():
    nominal = ArmParams()
    kp, kd, ki = tune_pid(nominal, m_load_max=20.0, omega=10.0, zeta=1 / math.sqrt(2))
    worst = np.zeros(3)
    for m in (0.0, 20.0):
        arm = ArmModel(ArmParams(m_load=m))
        for p in WORKSPACE:
            try:
                worst = np.maximum(worst, np.diag(arm.mass_matrix(arm.inverse_kinematics(p, "up"))))
            except UnreachablePoseError:
                pass
    np.testing.assert_allclose(kp, 100.0 * worst, rtol=1e-12)
    np.testing.assert_allclose(kd, 2 / math.sqrt(2) * 10.0 * worst, rtol=1e-12)
    # each joint as a lone inertia M <= M_max: s^3 M + Kd s^2 + Kp s + Ki is Hurwitz
    for i in range(3):
        for m in (0.05 * worst[i], worst[i]):
            assert np.roots([m, kd[i], kp[i], ki[i]]).real.max() < 0


def test_computed_torque_with_perfect_model_gives_designed_joint_dynamics():
    """qdd = qdd_ref + kp e + kd ed exactly (the joint-space analogue of p_dd = u)."""
    params = ArmParams(friction=(1.0, 0.5, 0.2))
    ctrl = JointControllerCore(JointControllerConfig(law="computed-torque", integral=(False,) * 3, nominal=params))
    arm = ArmModel(params)
    rng = np.random.default_rng(2)
    for _ in range(50):
        p_ref = np.array([0.9, 0.1, 1.0]) + rng.uniform(-0.1, 0.1, 3)
        v_ref, a_ref = rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3)
        q_ref, qd_ref, qdd_ref = ctrl.reference(p_ref, v_ref, a_ref)
        q = np.array(q_ref) + rng.uniform(-0.02, 0.02, 3)
        qd = np.array(qd_ref) + rng.uniform(-0.05, 0.05, 3)
        out = ctrl.output(q, qd, p_ref, v_ref, a_ref)
        qdd = arm.forward_dynamics(q, qd, out.tau)
        want = np.array(qdd_ref) + 100.0 * np.array(out.e_q) + 10 * math.sqrt(2) * (np.array(qd_ref) - qd)
        np.testing.assert_allclose(qdd, want, atol=1e-9)


def test_reference_conversion_is_consistent_with_the_kinematics():
    ctrl = JointControllerCore()
    arm = ctrl.model
    p_ref, v_ref, a_ref = np.array([0.85, -0.1, 0.9]), np.array([0.1, 0.2, -0.3]), np.array([1.0, -0.5, 0.2])
    q, qd, qdd = ctrl.reference(p_ref, v_ref, a_ref)
    np.testing.assert_allclose(arm.tip_position(q), p_ref, atol=1e-12)
    np.testing.assert_allclose(arm.jacobian(q) @ qd, v_ref, atol=1e-12)
    np.testing.assert_allclose(arm.jacobian(q) @ qdd + arm.jdot_qd(q, qd), a_ref, atol=1e-12)


def test_unreachable_and_singular_references_are_errors():
    ctrl = JointControllerCore()
    q = (0.0, 0.78, -2.06)
    with pytest.raises(UnreachablePoseError, match=r"p = \(2\.5, 0\.0, 0\.8\) is at distance 2\.5 m from the shoulder"):
        ctrl.output(q, (0, 0, 0), (2.5, 0.0, 0.8), (0, 0, 0), (0, 0, 0))
    with pytest.raises(SingularPoseError, match=r"reference p_ref = \(1\.6, 0\.0, 0\.8\): .*elbow straight"):
        ctrl.output(q, (0, 0, 0), (1.6, 0.0, 0.8), (0, 0, 0), (0, 0, 0))
    with pytest.raises(InvalidParameterError, match=r"law must be one of \('pid', 'computed-torque'\), got 'lqr'"):
        JointControllerConfig(law="lqr")


def test_joint_pid_fmu_passes_validation(fmus):
    assert validate_fmu(str(fmus["JointPidController"])) == []


@pytest.mark.parametrize("kind", ["joint-pid", "computed-torque"])
def test_controller_swap_through_configuration(fmus, tmp_path, kind):
    sc = build_scenario("exp2-integral", "mass", {"controller": kind, "t_end": 1.0})
    direct = simulate_direct(sc)
    assert main(["run", "exp2-integral", "--master", "fmpy", "--set", f"controller={kind}", "--set", "t_end=1.0",
                 "--out", str(tmp_path)]) == 0
    via_cli = read_csv(tmp_path / "exp2-integral.csv")
    ssp = export_ssp(sc, tmp_path / "joint.ssp", fmus)
    via_ssp = simulate_ssp(ssp, sc)
    for r in (via_cli, via_ssp, simulate_fmus(sc)):
        assert max(np.abs(r[f"plant.p[{i}]"] - direct[f"plant.p[{i}]"]).max() for i in (1, 2, 3)) <= 1e-9


def test_joint_fmu_reports_unreachable_reference(fmus):
    with FmuUnit(fmus["JointPidController"], "pid") as ctrl:
        ctrl.initialize(0.0, 1.0)
        ctrl.set({"p_ref[1]": 2.5, "p_ref[3]": 0.8})
        assert all(math.isfinite(v) for v in ctrl.get([f"tau[{i}]" for i in (1, 2, 3)]))
        with pytest.raises(FMICallException, match=r"status 2 \(discard\)"):
            ctrl.step(0.0, 1e-3)
        assert any(re.search(r"UnreachablePoseError: p = \(2\.5, 0\.0, 0\.8\)", m) for m in ctrl.errors())
