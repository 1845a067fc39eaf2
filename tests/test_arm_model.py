"""Independent checks of the hand-derived arm model: invariants, finite differences, Pinocchio."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmu_plant.arm import (ArmModel, ArmParams, InvalidParameterError, SingularPoseError,
                           UnreachablePoseError)

from conftest import require

pin = require("pinocchio")   # the pip package 'pin', a test dependency

# A general arm: non-slender links, off-centre centres of mass, friction, and a payload.
GENERAL = dict(I1=2.2, h0=0.7, m2=23.0, m3=17.0, l2=0.9, l3=0.7, lc2=0.35, lc3=0.42,
               I2=(0.08, 1.1, 1.05), I3=(0.05, 0.6, 0.62), friction=(1.5, 2.0, 0.7), g=9.81)


def general_params(m_load=7.5, load_model="mass", **kw):
    return ArmParams(**{**GENERAL, "m_load": m_load, "load_model": load_model, **kw})


def random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, size=(n, 3))
    qd = rng.uniform(-3.0, 3.0, size=(n, 3))
    qdd = rng.uniform(-5.0, 5.0, size=(n, 3))
    return q, qd, qdd


def pinocchio_model(params: ArmParams):
    """The same arm built independently as a Pinocchio kinematic tree.

    Joint frames: waist about +z at the base; shoulder at height h0 about -y
    (a positive angle raises the link's x axis towards +z); elbow at x = l2
    along link 2, also about -y. Link inertias are given in the link frame:
    x along the link (Ia), z in the arm's plane (Ip), y the joint axis (In).
    """
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -params.g])
    axis = np.array([0.0, -1.0, 0.0])
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "waist")
    model.appendBodyToJoint(j1, pin.Inertia(0.0, np.zeros(3), np.diag([0.0, 0.0, params.I1])),
                            pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRevoluteUnaligned(axis),
                        pin.SE3(np.eye(3), np.array([0.0, 0.0, params.h0])), "shoulder")
    Ia, Ip, In = params.I2
    model.appendBodyToJoint(j2, pin.Inertia(params.m2, np.array([params.lc2, 0, 0]),
                                            np.diag([Ia, In, Ip])), pin.SE3.Identity())
    j3 = model.addJoint(j2, pin.JointModelRevoluteUnaligned(axis),
                        pin.SE3(np.eye(3), np.array([params.l2, 0.0, 0.0])), "elbow")
    Ia, Ip, In = params.I3
    model.appendBodyToJoint(j3, pin.Inertia(params.m3, np.array([params.lc3, 0, 0]),
                                            np.diag([Ia, In, Ip])), pin.SE3.Identity())
    com = np.array([params.l3, 0.0, 0.0]) + np.array(params.load_com)
    if params.load_model == "mass" and params.m_load > 0:
        ixx, iyy, izz = params.load_inertia
        ixz = params.load_inertia_xz
        I_c = np.array([[ixx, 0.0, ixz], [0.0, iyy, 0.0], [ixz, 0.0, izz]])
        model.appendBodyToJoint(j3, pin.Inertia(params.m_load, com, I_c), pin.SE3.Identity())
    tip = model.addFrame(pin.Frame("tip", j3, 0, pin.SE3(np.eye(3), np.array([params.l3, 0, 0])),
                                   pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("payload_com", j3, 0, pin.SE3(np.eye(3), com), pin.FrameType.OP_FRAME))
    return model, tip


def pin_weight_torque(params, model, data, tip, q):
    """Generalised torque of the payload's weight in 'weight' mode: J^T f."""
    if params.load_model != "weight":
        return np.zeros(3)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    Jt = pin.getFrameJacobian(model, data, model.getFrameId("payload_com"), pin.LOCAL_WORLD_ALIGNED)[:3]
    return Jt.T @ np.array([0.0, 0.0, -params.m_load * params.g])


# ---------------------------------------------------------------------------- invariants
@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_mass_matrix_symmetric_positive_definite(load_model):
    arm = ArmModel(general_params(load_model=load_model))
    for q in random_states(200)[0]:
        M = arm.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 1e-3


@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_mdot_minus_2c_is_skew(load_model):
    arm = ArmModel(general_params(load_model=load_model))
    eps = 1e-6
    q_, qd_, _ = random_states(50, seed=2)
    for q, qd in zip(q_, qd_):
        # Mdot by central differences along the motion, independent of dM/dq
        Mdot = (arm.mass_matrix(q + eps * qd) - arm.mass_matrix(q - eps * qd)) / (2 * eps)
        S = Mdot - 2.0 * arm.coriolis_matrix(q, qd)
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-7)
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, arm.coriolis(q, qd),
                                   rtol=0, atol=1e-12)


def test_dM_matches_finite_differences():
    arm = ArmModel(general_params())
    eps = 1e-6
    for q in random_states(30, seed=3)[0]:
        d = arm.mass_matrix_derivatives(q)
        for k in range(3):
            e = np.zeros(3)
            e[k] = eps
            fd = (arm.mass_matrix(q + e) - arm.mass_matrix(q - e)) / (2 * eps)
            np.testing.assert_allclose(d[:, :, k], fd, atol=1e-8)


@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_energy_conserved_without_torque_and_friction(load_model):
    arm = ArmModel(general_params(load_model=load_model, friction=(0.0, 0.0, 0.0)))
    x0 = np.array([0.3, 0.4, -1.1, 1.2, -0.8, 2.0])

    def rhs(_t, s):
        return np.concatenate([s[3:], arm.forward_dynamics(s[:3], s[3:], (0.0, 0.0, 0.0))])

    sol = solve_ivp(rhs, (0, 5.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.linspace(0, 5, 101))
    E = np.array([arm.energy(s[:3], s[3:]) for s in sol.y.T])
    assert np.ptp(E) < 1e-6
    # and the motion is not trivial: kinetic and potential energy trade places
    U = np.array([arm.potential(s[:3]) for s in sol.y.T])
    assert np.ptp(U) > 10.0


def test_energy_balance_with_friction():
    """dE/dt = qd^T (tau - V qd): friction dissipates exactly what it should."""
    arm = ArmModel(general_params())
    q_, qd_, _ = random_states(20, seed=4)
    tau = np.array([10.0, -30.0, 5.0])
    eps = 1e-6
    for q, qd in zip(q_, qd_):
        qdd = arm.forward_dynamics(q, qd, tau)
        Ep = arm.energy(q + eps * qd + 0.5 * eps**2 * qdd, qd + eps * qdd)
        Em = arm.energy(q - eps * qd + 0.5 * eps**2 * qdd, qd - eps * qdd)
        dE = (Ep - Em) / (2 * eps)
        assert dE == pytest.approx(qd @ (tau - arm.friction_torque(qd)), abs=1e-5)


# ---------------------------------------------------------------------------- kinematics
def test_jacobian_matches_finite_differences():
    arm = ArmModel(general_params())
    eps = 1e-6
    for q in random_states(50, seed=5)[0]:
        J = arm.jacobian(q)
        fd = np.column_stack([(arm.tip_position(q + eps * e) - arm.tip_position(q - eps * e))
                              / (2 * eps) for e in np.eye(3)])
        np.testing.assert_allclose(J, fd, atol=1e-9)
        assert np.linalg.det(J) == pytest.approx(arm.jacobian_det(q), abs=1e-12)


def test_jdot_qd_matches_finite_differences():
    arm = ArmModel(general_params())
    eps = 1e-6
    q_, qd_, _ = random_states(50, seed=6)
    for q, qd in zip(q_, qd_):
        Jdot = (arm.jacobian(q + eps * qd) - arm.jacobian(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(arm.jdot_qd(q, qd), Jdot @ qd, atol=1e-8)


def test_closed_form_jacobian_solve():
    arm = ArmModel(general_params())
    rng = np.random.default_rng(7)
    for q in random_states(50, seed=7)[0]:
        w = rng.normal(size=3)
        try:
            x = arm.solve_jacobian(q, w)
        except SingularPoseError:
            continue
        np.testing.assert_allclose(arm.jacobian(q) @ x, w, atol=1e-9 * max(1, np.abs(x).max()))


def test_singular_poses_give_clear_errors():
    arm = ArmModel()
    with pytest.raises(SingularPoseError, match=r"elbow straight or folded.*\|sin q3\| = 0"):
        arm.solve_jacobian([0.1, 0.3, 0.0], [0, 0, 1])
    # tip over the waist axis: cos(pi/3) + cos(2 pi/3) = 0 with l2 = l3
    with pytest.raises(SingularPoseError, match=r"the tip is .* m from the waist axis"):
        arm.solve_jacobian([0.0, math.pi / 3, math.pi / 3], [0, 0, 1])


@pytest.mark.parametrize("elbow", ["up", "down"])
def test_inverse_kinematics_round_trip(elbow):
    arm = ArmModel(general_params())
    rng = np.random.default_rng(8)
    n = 0
    while n < 200:
        p = rng.uniform([-1.5, -1.5, -0.8], [1.5, 1.5, 2.2])
        try:
            q = arm.inverse_kinematics(p, elbow=elbow)
        except UnreachablePoseError:
            continue
        n += 1
        np.testing.assert_allclose(arm.tip_position(q), p, atol=1e-12)
        assert (q[2] > 0) == (elbow == "down")


def test_inverse_kinematics_unreachable():
    with pytest.raises(UnreachablePoseError, match=r"distance 2 m from the shoulder; the arm reaches \[0, 1.6\] m"):
        ArmModel().inverse_kinematics([2.0, 0.0, 0.8])


# ---------------------------------------------------------------------------- Pinocchio
@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_dynamics_agree_with_pinocchio(load_model):
    params = general_params(load_model=load_model, friction=(0.0, 0.0, 0.0))
    arm = ArmModel(params)
    model, tip = pinocchio_model(params)
    data = model.createData()
    q_, qd_, qdd_ = random_states(100, seed=9)
    for q, qd, qdd in zip(q_, qd_, qdd_):
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(arm.mass_matrix(q), M_pin, rtol=0, atol=1e-9)
        g_pin = pin.computeGeneralizedGravity(model, data, q) - pin_weight_torque(params, model, data, tip, q)
        np.testing.assert_allclose(arm.gravity(q), g_pin, rtol=0, atol=1e-9)
        nle = pin.nonLinearEffects(model, data, q, qd)
        np.testing.assert_allclose(arm.coriolis(q, qd), nle - pin.computeGeneralizedGravity(model, data, q),
                                   rtol=0, atol=1e-9)
        C_pin = pin.computeCoriolisMatrix(model, data, q, qd)
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, C_pin @ qd, atol=1e-9)
        tau_pin = pin.rnea(model, data, q, qd, qdd) - pin_weight_torque(params, model, data, tip, q)
        np.testing.assert_allclose(arm.inverse_dynamics(q, qd, qdd), tau_pin, rtol=0, atol=1e-9)
        np.testing.assert_allclose(arm.forward_dynamics(q, qd, tau_pin), qdd, rtol=0, atol=1e-9)


def test_kinematics_agree_with_pinocchio():
    params = general_params()
    arm = ArmModel(params)
    model, tip = pinocchio_model(params)
    data = model.createData()
    q_, qd_, _ = random_states(100, seed=10)
    for q, qd in zip(q_, qd_):
        pin.forwardKinematics(model, data, q, qd, np.zeros(3))
        pin.updateFramePlacements(model, data)
        np.testing.assert_allclose(arm.tip_position(q), data.oMf[tip].translation, atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, tip, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(arm.jacobian(q), J, rtol=0, atol=1e-9)
        a = pin.getFrameClassicalAcceleration(model, data, tip, pin.LOCAL_WORLD_ALIGNED).linear
        np.testing.assert_allclose(arm.jdot_qd(q, qd), a, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------- paper form
def test_corrected_paper_form_equals_lagrangian_model():
    """The paper's absolute-angle model, with its typos corrected, is our model (slender links)."""
    params = ArmParams(m_load=20.0)
    arm = ArmModel(params)
    c = arm.paper_coefficients()
    assert (c.A2, c.A3) == pytest.approx((c.J22, c.J33), abs=1e-12)  # slender links
    T = np.array([[1, 0, 0], [0, 1, 0], [0, 1, 1]], dtype=float)  # omega = T qd
    q_, qd_, _ = random_states(50, seed=11)
    for q, qd in zip(q_, qd_):
        C2, S2 = math.cos(q[1]), math.sin(q[1])
        C3, S3 = math.cos(q[2]), math.sin(q[2])
        C23, S23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
        w1, w2, w3 = T @ qd
        M = np.array([[c.J11 + c.J22 * C2**2 + c.J33 * C23**2 + 2 * c.J23 * C2 * C23, 0, 0],
                      [0, c.J22, c.J23 * C3], [0, c.J23 * C3, c.J33]])
        # the printed n(q, omega), with gravity in our convention (angles from the
        # horizontal: M2 C2, M3 C(2+3)) and without the stray M3 S(2+3) in row 2
        n = -np.array([
            (2 * c.J23 * S2 * C23 + 2 * c.J22 * S2 * C2) * w1 * w2
            + (2 * c.J23 * S23 * C2 + 2 * c.J33 * S23 * C23) * w1 * w3,
            -(c.J23 * C23 * S2 + c.J22 * C2 * S2) * w1**2 + c.J23 * S3 * w3**2 - c.M2 * C2,
            -(c.J23 * C2 * S23 + c.J33 * C23 * S23) * w1**2 - c.J23 * S3 * w2**2 - c.M3 * C23,
        ])
        # M(q) omegadot + n = sigma with sigma = T^-T tau; omegadot = T qdd
        Mq = T.T @ M @ T
        np.testing.assert_allclose(Mq, arm.mass_matrix(q), atol=1e-12)
        # velocity terms: T^T (M Tdot qd + n) with Tdot = 0
        np.testing.assert_allclose(T.T @ n, arm.coriolis(q, qd) + arm.gravity(q), atol=1e-10)


def test_printed_m11_without_factor_two_is_wrong():
    """The printed M11 (J23 C2 C(2+3), no factor 2) disagrees with Pinocchio."""
    params = ArmParams()
    c = ArmModel(params).paper_coefficients()
    model, _ = pinocchio_model(params)
    q = np.array([0.0, 0.3, 0.5])
    C2, C23 = math.cos(0.3), math.cos(0.8)
    printed = c.J11 + c.J22 * C2**2 + c.J33 * C23**2 + c.J23 * C2 * C23
    M11_pin = pin.crba(model, model.createData(), q)[0, 0]
    assert abs(printed - M11_pin) > 1.0
    assert M11_pin == pytest.approx(printed + c.J23 * C2 * C23, abs=1e-12)


# ---------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("kw, match", [
    (dict(m2=-1.0), r"m2 must be > 0, got -1\.0"),
    (dict(l3=0.0), r"l3 must be > 0, got 0\.0"),
    (dict(m_load=-2.0), r"m_load must be >= 0, got -2\.0"),
    (dict(g=float("nan")), r"g must be >= 0 and finite, got nan"),
    (dict(load_model="spring"), r"load_model must be one of \('mass', 'weight'\), got 'spring'"),
    (dict(I2=(1.0, 0.1, 0.1)), r"I2 = \(1\.0, 0\.1, 0\.1\) violates the triangle inequality"),
    (dict(friction=(0, -1, 0)), r"friction\[2\] must be >= 0, got -1\.0"),
    (dict(tau_max=(500, 0, 500)), r"tau_max\[2\] must be > 0, got 0\.0"),
    (dict(I3=(0.1, 0.2)), r"I3 must be 3 real numbers, got \(0\.1, 0\.2\)"),
    (dict(lc2=-0.1), r"lc2 must lie on the link, in \[0, l2 = 0\.8\] m, got -0\.1"),
    (dict(lc2=0.81), r"lc2 must lie on the link, in \[0, l2 = 0\.8\] m, got 0\.81"),
    (dict(l3=0.6, lc3=0.7), r"lc3 must lie on the link, in \[0, l3 = 0\.6\] m, got 0\.7"),
    (dict(lc3=-1e-9), r"lc3 must lie on the link, in \[0, l3 = 0\.8\] m, got -1e-09"),
    (dict(h0=-0.2), r"h0 must be >= 0 \(the shoulder is above the base\), got -0\.2"),
])
def test_invalid_parameters_are_named(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        ArmParams(**kw)


def test_geometry_limits_are_accepted():
    """The ends of the valid ranges are physical: a centre of mass at a joint, the shoulder at the base."""
    p = ArmParams(lc2=0.0, lc3=0.8, h0=0.0)
    assert (p.lc2, p.lc3, p.h0) == (0.0, 0.8, 0.0)


# ---------------------------------------------------------------------------- the scalar API
def test_inverse_and_forward_dynamics_are_inverse_to_each_other():
    """joint_torque (the controllers' inverse dynamics) undoes joint_acceleration (the plant's)."""
    arm = ArmModel(general_params())
    q_, qd_, qdd_ = random_states(100, seed=12)
    for q, qd, qdd in zip(q_, qd_, qdd_):
        tau = arm.joint_torque(q[1], q[2], *qd, *qdd)
        np.testing.assert_allclose(arm.joint_acceleration(*q, *qd, *tau), qdd, rtol=0, atol=1e-10)
        # the vector API is the same function
        np.testing.assert_array_equal(arm.inverse_dynamics(q, qd, qdd), tau)


def test_kinematics_is_position_velocity_and_velocity_product():
    """One evaluation gives p, J qd and Jdot qd, each equal to its independent definition."""
    arm = ArmModel(general_params())
    q_, qd_, _ = random_states(50, seed=13)
    eps = 1e-6
    for q, qd in zip(q_, qd_):
        k = np.array(arm.kinematics(arm.shape(*q), *qd))
        np.testing.assert_allclose(k[3:6], arm.jacobian(q) @ qd, atol=1e-12)
        # p(q + eps qd) - p(q - eps qd) = 2 eps J qd + O(eps^3): the velocity from the position
        np.testing.assert_allclose((arm.tip_position(q + eps * qd) - arm.tip_position(q - eps * qd)) / (2 * eps),
                                   k[3:6], atol=1e-8)
        np.testing.assert_allclose(k[:3], arm.tip_position(q), atol=0)
        p, v = arm.tip(*q, *qd)
        np.testing.assert_array_equal(np.concatenate([p, v]), k[:6])


def test_saturation_test_and_clip():
    from fmu_plant.arm import exceeds

    arm = ArmModel(ArmParams(tau_max=(10.0, 20.0, 30.0)))
    assert arm.saturate((-11.0, 19.5, 31.0)) == (-10.0, 19.5, 30.0)
    assert exceeds((-11.0, 0.0, 0.0), arm.tau_max)
    assert not exceeds((10.0, -20.0, 30.0), arm.tau_max)   # at the limit is not beyond it
    assert exceeds((0.0, 0.0, -30.5), arm.tau_max)


def test_with_updates_rejects_unknown_names():
    with pytest.raises(InvalidParameterError, match=r"unknown arm parameter 'mass2'"):
        ArmParams().with_updates(mass2=3.0)


# ---------------------------------------------------------------------------- a rigid payload
RIGID_LOAD = dict(m_load=12.0, load_com=(0.1, 0.0, -0.06), load_inertia=(0.05, 0.11, 0.09), load_inertia_xz=0.02)


@pytest.mark.parametrize("load_model", ["mass", "weight"])
def test_rigid_payload_agrees_with_pinocchio_to_1e_12(load_model):
    """A payload with its centre of mass off the tip and an inertia tensor with a product, on the general
    arm: M, Coriolis, gravity, inverse and forward dynamics against Pinocchio's own algorithms (the payload
    is a body of Pinocchio's tree, its weight in ``weight`` mode the Jacobian of its centre of mass)."""
    params = general_params(load_model=load_model, friction=(0.0, 0.0, 0.0), **RIGID_LOAD)
    arm = ArmModel(params)
    model, tip = pinocchio_model(params)
    data = model.createData()
    q_, qd_, qdd_ = random_states(100, seed=21)
    for q, qd, qdd in zip(q_, qd_, qdd_):
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(arm.mass_matrix(q), M_pin, rtol=0, atol=1e-12)
        weight = pin_weight_torque(params, model, data, tip, q)
        np.testing.assert_allclose(arm.gravity(q), pin.computeGeneralizedGravity(model, data, q) - weight,
                                   rtol=0, atol=1e-12)
        nle = pin.nonLinearEffects(model, data, q, qd)
        np.testing.assert_allclose(arm.coriolis(q, qd), nle - pin.computeGeneralizedGravity(model, data, q),
                                   rtol=0, atol=1e-12)
        tau_pin = pin.rnea(model, data, q, qd, qdd) - weight
        np.testing.assert_allclose(arm.inverse_dynamics(q, qd, qdd), tau_pin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(arm.forward_dynamics(q, qd, tau_pin), qdd, rtol=0, atol=1e-12)
        assert abs(arm.potential(q) - ArmModel(params).potential(q)) == 0.0


def test_rigid_payload_conserves_energy_and_mdot_minus_2c_is_skew():
    params = general_params(friction=(0.0, 0.0, 0.0), **RIGID_LOAD)
    arm = ArmModel(params)

    def rhs(_t, s):
        return [*s[3:], *arm.forward_dynamics(s[:3], s[3:], (0.0, 0.0, 0.0))]

    s0 = [0.3, 0.4, -1.1, 1.0, -0.7, 1.5]
    sol = solve_ivp(rhs, (0.0, 3.0), s0, method="DOP853", rtol=1e-12, atol=1e-12)
    E = [arm.energy(s[:3], s[3:]) for s in sol.y.T]
    assert max(E) - min(E) < 1e-6
    q, qd = np.array(s0[:3]), np.array(s0[3:])
    eps = 1e-6
    Md = (arm.mass_matrix(q + eps * qd) - arm.mass_matrix(q - eps * qd)) / (2 * eps)
    N = Md - 2.0 * arm.coriolis_matrix(q, qd)
    np.testing.assert_allclose(N, -N.T, atol=1e-7)


@pytest.mark.parametrize("kw, match", [
    (dict(load_com=(0.1, 0.02, 0.0)),
     r"load_com\[2\] = 0\.02: the payload's centre of mass must lie in the arm's plane"),
    (dict(load_inertia=(0.1, 0.01, 0.01)), r"is not the inertia of a rigid body"),
    (dict(load_inertia=(0.1, 0.1, 0.1), load_inertia_xz=0.2), r"is not the inertia of a rigid body"),
])
def test_invalid_rigid_payloads_are_named(kw, match):
    with pytest.raises(InvalidParameterError, match=match):
        ArmParams(m_load=5.0, **kw)
