"""The generic planar chain (fmu_plant.chain) from its description: the two-link arm against the textbook closed
form and Pinocchio, a three-link chain against Pinocchio (n from the data), the invariants of the dynamics, the
description's checks, the batch on numpy, and the traced C bit for bit."""
import dataclasses
import math

import numpy as np
import pytest

from fmu_common.errors import InvalidParameterError, SingularPoseError, UnreachablePoseError
from fmu_common.xp import NUMPY
from fmu_plant.chain import (ARMS_DIR, ChainDescription, ChainModel, Joint, Link, load_description,
                             parameter_names, parameter_values)

from conftest import require

PLANAR3 = """
name = "planar3"
g = 9.81
base_height = 0.4
[[link]]
length = 0.6
mass = 5.0
com = 0.2
inertia = 0.3
[[link]]
length = 0.45
mass = 2.5
[[link]]
length = 0.3
mass = 1.2
com = 0.3
inertia = 0.0
[[joint]]
friction = 2.0
[[joint]]
friction = 0.7
[[joint]]
friction = 0.1
[payload]
mass = 0.8
model = "{model}"
"""

TOL = 1e-12     # |ours - theirs| <= TOL * max(1, max |theirs|): absolute below 1, relative above


def planar2(model="mass") -> ChainDescription:
    return dataclasses.replace(load_description("planar2"), load_model=model)


def planar3(tmp_path, model="mass") -> ChainDescription:
    path = tmp_path / f"planar3_{model}.toml"
    path.write_text(PLANAR3.format(model=model))
    return load_description(path)


def states(rng, n, count=200):
    for _ in range(count):
        yield (rng.uniform(-math.pi, math.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-10.0, 10.0, n),
               rng.uniform(-50.0, 50.0, n))


def close(ours, theirs, what, tol=TOL) -> float:
    """Assert the criterion of TOL and return the error in its units (the absolute error over max(1, scale))."""
    ours, theirs = np.asarray(ours, float), np.asarray(theirs, float)
    assert ours.shape == theirs.shape, what
    err = float(np.abs(ours - theirs).max() / max(1.0, float(np.abs(theirs).max())))
    assert err <= tol, (what, ours, theirs)
    return err


def textbook(d: ChainDescription, q, qd):
    """The two-link planar arm's closed form (Spong, Hutchinson, Vidyasagar, sec. 7.3), the payload as a point
    mass at the tip (inertial mL, gravitational mW): M, C qd, g."""
    (a, b) = d.links
    l1, l2, m1, m2, lc1, lc2, I1, I2 = a.length, b.length, a.mass, b.mass, a.com, b.com, a.inertia, b.inertia
    mW = d.m_load
    mL = mW if d.load_model == "mass" else 0.0
    c1, c2, c12, s2 = math.cos(q[0]), math.cos(q[1]), math.cos(q[0] + q[1]), math.sin(q[1])
    m11 = I1 + I2 + m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2) + mL * (
        l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * c2)
    m12 = I2 + m2 * (lc2 ** 2 + l1 * lc2 * c2) + mL * (l2 ** 2 + l1 * l2 * c2)
    m22 = I2 + m2 * lc2 ** 2 + mL * l2 ** 2
    hh = -(m2 * lc2 + mL * l2) * l1 * s2
    c = (hh * (2 * qd[0] * qd[1] + qd[1] ** 2), -hh * qd[0] ** 2)
    g = d.g
    g2 = (m2 * lc2 + mW * l2) * g * c12
    return np.array([[m11, m12], [m12, m22]]), np.array(c), np.array([(m1 * lc1 + (m2 + mW) * l1) * g * c1 + g2, g2])


# ---------------------------------------------------------------------- the description
def test_the_two_link_arm_is_a_file_in_the_arms_folder():
    d = load_description("planar2")
    assert (ARMS_DIR / "planar2.toml").is_file() and d.name == "planar2"
    assert (d.n, d.m, d.task) == (2, 2, ("x", "z"))
    assert [link.inertia for link in d.links] == [4.0 * 0.25 / 12.0, 3.0 * 0.25 / 12.0]     # slender rods
    assert load_description(ARMS_DIR / "planar2.toml") == d
    model = ChainModel(d)
    assert model.mass_matrix((0.0, 0.0)).shape == (2, 2) and model.jacobian((0.0, 0.0)).shape == (2, 2)


@pytest.mark.parametrize("text, match", [
    ("name = 'x'\n[[link]]\nlength = 1.0\nmass = 1.0\n", "1 links need 1 joints, got 0"),
    ("name = 'x'\n[[joint]]\n", "a chain needs at least one link"),
    ("name = 'x'\nspeed = 1\n", "unknown key 'speed'"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\ncolour = 2\n[[joint]]\n", "link 1: unknown key 'colour'"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\ncom = 1.5\n[[joint]]\n", r"com must lie on the link, in \[0, length"),
    ("[[link]]\nlength = 1.0\nmass = 0.0\n[[joint]]\n", "mass must be > 0"),
    ("[[link]]\nlength = 1.0\n[[joint]]\n", "missing 1 required positional argument: 'mass'"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\nfriction = -1.0\n", "friction must be >= 0"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\ntau_max = 0\n", "tau_max must be > 0"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\n[payload]\nmodel = 'both'\n", "load_model must be one of"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\n[payload]\nmass = -1\n", "m_load must be >= 0"),
    ("[[link]]\nlength = 1.0\nmass = true\n[[joint]]\n", "mass must be a real number, got True"),
    ("link = 3\n", "'link' and 'joint' must be arrays of tables"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\n[start]\nq0 = [0.1, 0.2]\n",
     r"q0 must be 1 finite angles .*\[0.1, 0.2\]"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\n[start]\nq0 = [nan]\n", "q0 must be 1 finite angles"),
    ("[[link]]\nlength = 1.0\nmass = 1.0\n[[joint]]\n[start]\nqd0 = [0.0]\n", r"\[start\]: unknown key 'qd0'"),
    ("name = \n", "not valid TOML"),
])
def test_a_wrong_description_is_refused_naming_the_mistake(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidParameterError, match=match):
        load_description(path)


def test_the_start_pose_is_data_and_not_physics(tmp_path):
    d = load_description("planar2")
    assert d.q0 == d.start == (-0.2, 1.6)
    bare = dataclasses.replace(d, q0=None)
    assert bare.start == (0.0, 0.0) and bare == d and hash(bare) == hash(d)     # the same arm


def test_an_unknown_arm_names_the_known_ones():
    with pytest.raises(FileNotFoundError, match=r"no arm description .*nope\.toml.*\['planar2'\]"):
        load_description("nope")


def test_the_parameter_vector_lists_every_value_of_the_description(tmp_path):
    d = planar3(tmp_path)
    values = parameter_values(d)
    assert tuple(values) == parameter_names(3) and len(values) == 5 * 3 + 3
    assert (values["l2"], values["lc2"], values["I3"], values["friction1"], values["base_height"]) == (
        0.45, 0.225, 0.0, 2.0, 0.4)


# ---------------------------------------------------------------------- against the closed form and Pinocchio
@pytest.mark.parametrize("model", ["mass", "weight"])
def test_two_links_equal_the_textbook_closed_form(model):
    d = planar2(model)
    ours = ChainModel(d)
    rng = np.random.default_rng(3)
    worst = [0.0, 0.0, 0.0]
    for q, qd, _, _ in states(rng, 2):
        M, c, g = textbook(d, q, qd)
        errors = close(ours.mass_matrix(q), M, "M"), close(ours.coriolis(q, qd), c, "C qd"), close(
            ours.gravity(q), g, "g")
        worst = [max(a, b) for a, b in zip(worst, errors)]
    print(f"\nplanar2 ({model}) against the closed form, worst: M {worst[0]:.1e}, C qd {worst[1]:.1e}, "
          f"g {worst[2]:.1e}")


def pinocchio_errors(d: ChainDescription, seed: int) -> dict:
    """The worst error (the units of :func:`close`) of each quantity against Pinocchio over 200 random states."""
    require("pinocchio")
    from fmu_plant.pinocchio_chain import PinocchioChain

    ours, theirs = ChainModel(d), PinocchioChain(d)
    assert theirs.model.nq == d.n
    worst = {}
    rng = np.random.default_rng(seed)
    for q, qd, qdd, tau in states(rng, d.n):
        pos, J = theirs.tip_placement(q), theirs.tip_jacobian(q)
        assert pos[1] == 0.0 and np.all(J[1] == 0.0)                  # the chain stays in its plane
        pairs = {
            "M": (ours.mass_matrix(q), theirs.mass_matrix(q)),
            "C qd": (ours.coriolis(q, qd), theirs.coriolis(q, qd)),
            "C qd + g": (ours.coriolis(q, qd) + ours.gravity(q), theirs.nonlinear_effects(q, qd)),
            "g": (ours.gravity(q), theirs.gravity(q)),
            "RNEA": (ours.inverse_dynamics(q, qd, qdd), theirs.inverse_dynamics(q, qd, qdd)),
            "ABA": (ours.forward_dynamics(q, qd, tau), theirs.forward_dynamics(q, qd, tau)),
            "tip": (ours.tip_position(q), pos[[0, 2]]),
            "J": (ours.jacobian(q), J[[0, 2]]),
            "Jdot qd": (ours.jdot_qd(q, qd), theirs.tip_jdot_qd(q, qd)[[0, 2]]),
        }
        for what, (a, b) in pairs.items():
            worst[what] = max(worst.get(what, 0.0), close(a, b, what))
    print(f"\n{d.name} ({d.load_model}) against Pinocchio, worst |ours - pin| / max(1, |pin|): "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    return worst


@pytest.mark.parametrize("model", ["mass", "weight"])
def test_two_links_equal_pinocchio_on_the_generated_urdf(model):
    worst = pinocchio_errors(planar2(model), 11)
    assert set(worst) == {"M", "C qd", "C qd + g", "g", "RNEA", "ABA", "tip", "J", "Jdot qd"}


@pytest.mark.parametrize("model", ["mass", "weight"])
def test_three_links_equal_pinocchio_the_size_from_the_description(tmp_path, model):
    d = planar3(tmp_path, model)
    assert ChainModel(d).mass_matrix(np.zeros(3)).shape == (3, 3)
    pinocchio_errors(d, 12)


def test_the_urdf_is_generated_from_the_data(tmp_path):
    from fmu_plant.pinocchio_chain import chain_urdf

    d = planar3(tmp_path)
    urdf = chain_urdf(d)
    assert urdf.count('type="revolute"') == 3 and '<mass value="0.8"/>' in urdf
    assert '<origin xyz="0 0 0.4" rpy="0 0 0"/><axis xyz="0 -1 0"/>' in urdf
    assert '<mass value="0.8"/>' not in chain_urdf(dataclasses.replace(d, load_model="weight"))


# ---------------------------------------------------------------------- invariants
@pytest.fixture(params=["planar2-mass", "planar2-weight", "planar3-mass", "planar3-weight"])
def chain(request, tmp_path):
    arm, model = request.param.split("-")
    return ChainModel(planar2(model) if arm == "planar2" else planar3(tmp_path, model))


def test_the_mass_matrix_is_symmetric_positive_definite(chain):
    rng = np.random.default_rng(4)
    for q, _, _, _ in states(rng, chain.n):
        M = chain.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_the_derivatives_of_m_and_the_christoffel_c(chain):
    """dM/dq by central differences; C(q, qd) qd of the Christoffel symbols equals the velocity-product form; and
    Mdot - 2C is skew-symmetric."""
    rng = np.random.default_rng(5)
    h = 1e-6
    for q, qd, _, _ in states(rng, chain.n, 50):
        dM = chain.mass_matrix_derivatives(q)
        for m in range(chain.n):
            e = np.eye(chain.n)[m] * h
            fd = (chain.mass_matrix(q + e) - chain.mass_matrix(q - e)) / (2 * h)
            np.testing.assert_allclose(dM[:, :, m], fd, rtol=0, atol=1e-8)
        C = chain.coriolis_matrix(q, qd)
        close(C @ qd, chain.coriolis(q, qd), "C(q, qd) qd")
        N = dM @ qd - 2.0 * C
        close(N + N.T, np.zeros_like(N), "Mdot - 2C skew")


def test_the_energy_balance(chain):
    """dE/dt along the motion (central differences of E) equals the power of the torques less friction."""
    rng = np.random.default_rng(6)
    h = 1e-6
    for q, qd, _, tau in states(rng, chain.n, 50):
        qdd = chain.forward_dynamics(q, qd, tau)
        dE = (chain.energy(q + h * qd, qd + h * qdd) - chain.energy(q - h * qd, qd - h * qdd)) / (2 * h)
        power = qd @ (tau - chain.friction_torque(qd))
        assert abs(dE - power) <= 1e-6 * max(1.0, abs(power)), (dE, power)


def test_the_jacobian_and_its_velocity_product_by_differences(chain):
    rng = np.random.default_rng(7)
    h = 1e-6
    for q, qd, qdd, _ in states(rng, chain.n, 50):
        J = chain.jacobian(q)
        fd = np.stack([(chain.tip_position(q + h * e) - chain.tip_position(q - h * e)) / (2 * h)
                       for e in np.eye(chain.n)], axis=1)
        np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8)
        jd = (chain.jacobian(q + h * qd) - chain.jacobian(q - h * qd)) @ qd / (2 * h)
        np.testing.assert_allclose(chain.jdot_qd(q, qd), jd, rtol=0, atol=1e-7)
        close(chain.tip_velocity(q, qd), J @ qd, "J qd")
        tau = chain.inverse_dynamics(q, qd, qdd)
        close(chain.forward_dynamics(q, qd, tau), qdd, "forward(inverse)")
        w = rng.uniform(-1.0, 1.0, 2)
        if chain.manipulability(q) > 1e-2:
            close(J @ chain.solve_jacobian(q, w), w, "J solve")


def test_inverse_kinematics_both_elbows_and_the_limits():
    model = ChainModel(planar2())
    rng = np.random.default_rng(8)
    for _ in range(200):
        p = model.tip_position(rng.uniform(-math.pi, math.pi, 2))
        for elbow, sign in (("up", -1.0), ("down", 1.0)):
            q = model.inverse_kinematics(p, elbow)
            close(model.tip_position(q), p, "IK")
            assert np.sign(q[1]) in (sign, 0.0)
    with pytest.raises(UnreachablePoseError, match=r"at distance 1\.1 m .* reaches \[0, 1\] m"):
        model.inverse_kinematics((1.1, 0.0))
    with pytest.raises(InvalidParameterError, match="elbow must be 'up' or 'down'"):
        model.inverse_kinematics((0.5, 0.0), "left")


def test_singular_poses_and_the_square_jacobian(tmp_path):
    model = ChainModel(planar2())
    for q2 in (0.3, -1.2, 2.5):
        assert model.jacobian_det((0.4, q2)) == pytest.approx(0.25 * math.sin(q2), rel=1e-14)
        assert model.manipulability((0.4, q2)) == pytest.approx(abs(math.sin(q2)), rel=1e-14)
    with pytest.raises(SingularPoseError, match=r"singular pose q = \(0\.4, 0\) rad: manipulability 0\.000e\+00"):
        model.solve_jacobian((0.4, 0.0), (1.0, 0.0))
    assert model.check_pose((0.4, 0.5)) is False
    three = ChainModel(planar3(tmp_path))
    with pytest.raises(InvalidParameterError, match="the chain has 3"):
        three.jacobian_det((0.0, 0.1, 0.2))
    with pytest.raises(InvalidParameterError, match="a chain of 3 is redundant for"):
        three.inverse_kinematics((0.5, 0.5))
    one = ChainModel(ChainDescription("one", (Link(1.0, 1.0),), (Joint(),)))
    assert one.manipulability((0.3,)) == 0.0 and one.jacobian((0.3,)).shape == (2, 1)
    with pytest.raises(InvalidParameterError, match="expected 2 values, got 3"):
        model.forward_dynamics((0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0))


def test_one_link_is_a_pendulum():
    link = Link(0.8, 2.0, 0.5, 0.1)
    d = ChainDescription("pendulum", (link,), (Joint(friction=0.3),), m_load=0.5)
    model = ChainModel(d)
    q, qd, tau = 0.7, -1.3, 2.0
    inertia = 0.1 + 2.0 * 0.25 + 0.5 * 0.64
    torque = tau - 0.3 * qd - (2.0 * 0.5 + 0.5 * 0.8) * 9.81 * math.cos(q)
    close(model.forward_dynamics((q,), (qd,), (tau,)), [torque / inertia], "pendulum")
    close(model.coriolis((q,), (qd,)), [0.0], "no velocity product of one link", tol=1e-15)


def test_a_batch_on_numpy_is_each_case(tmp_path):
    d = planar3(tmp_path)
    one, batch = ChainModel(d), ChainModel(d, NUMPY)
    rng = np.random.default_rng(9)
    q, qd, tau = (rng.uniform(-2.0, 2.0, (3, 64)) for _ in range(3))
    qdd = batch.forward_dynamics(q, qd, tau)
    M = batch.mass_matrix(q)
    assert qdd.shape == (3, 64) and M.shape == (3, 3, 64)
    for k in range(64):
        np.testing.assert_allclose(qdd[:, k], one.forward_dynamics(q[:, k], qd[:, k], tau[:, k]), rtol=1e-13,
                                   atol=1e-13)
        np.testing.assert_allclose(M[:, :, k], one.mass_matrix(q[:, k]), rtol=1e-14, atol=1e-15)
    assert np.array(batch.saturate(np.array([[100.0, -5.0], [-200.0, 0.0], [1.0, 101.0]]))).tolist() == [
        [100.0, -5.0], [-100.0, 0.0], [1.0, 100.0]]


# ---------------------------------------------------------------------- traced into C
@pytest.mark.parametrize("arm", ["planar2", "planar3"])
def test_the_traced_c_forward_dynamics_and_tip_are_pythons_to_the_bit(tmp_path, arm):
    from plain_c import Unit, bits

    from fmu_plant.chain_kernel import c_source, forward_dynamics_function, tip_function

    base = planar2() if arm == "planar2" else planar3(tmp_path)
    n = base.n
    unit = Unit(c_source(n), [forward_dynamics_function(n), tip_function(n)], "chain_")
    rng = np.random.default_rng(10)
    compared = 0
    for model in ("mass", "weight"):
        d = dataclasses.replace(base, load_model=model)
        ours = ChainModel(d)
        params = list(parameter_values(d).values())
        for q, qd, _, tau in states(rng, n, 100):
            q, qd, tau = (list(map(float, v)) for v in (q, qd, tau))
            status, qdd = unit("forward_dynamics", q, qd, tau, params, 1.0 if model == "mass" else 0.0)
            assert status == 0 and bits(qdd) == bits(ours.forward_dynamics(q, qd, tau))
            status, tip = unit("tip", q + qd, params, 1.0 if model == "mass" else 0.0)
            assert status == 0
            assert bits(tip) == bits((*ours.tip_position(q), *ours.tip_velocity(q, qd)))
            compared += 1
    assert compared == 200
