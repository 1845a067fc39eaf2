"""The batched direct simulation of the planar two-link arm (a chain described as data): each case equals the scalar
loop of its plant and controller cores, failures are per case, and the chains' batch (ChainBatch) equals ChainModel
case by case."""
from dataclasses import dataclass, replace

import numpy as np
import pytest

from arm_app.batch import simulate_batch, task_config
from arm_app.scenarios import build_scenario
from fmu_common.errors import InvalidParameterError, SingularPoseError
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.parameters import described_controller_table
from fmu_plant.arm import ArmParams
from fmu_plant.chain import ChainBatch, ChainDescription, ChainEquations, ChainModel, Joint, Link, load_description
from fmu_plant.plant import ArmPlantCore, batch_model
from fmu_trajectory.parameters import TRAJECTORY_TABLE

ARM = load_description("planar2")
AXES = tuple("xyz".index(a) for a in ARM.task)
H, T_END, Q0 = 1e-3, 1.5, (-0.2, 1.6)
TIP = tuple(float(v) for v in ChainModel(ARM).tip_position(Q0))
LIFT = {"scenario": 2, "lift.x0": TIP[0], "lift.z0": TIP[1], "lift.accel": 0.5, "lift.t_acc": 0.4,
        "lift.t_cruise": 0.5, "lift.t_start": 0.2}


@dataclass(frozen=True)
class OnAxes:
    """A 3-D task reference on some of its axes only."""

    reference: object
    axes: tuple

    def evaluate(self, t):
        return tuple(tuple(c[i] for i in self.axes) for c in self.reference.evaluate(t))


TRAJECTORY = TRAJECTORY_TABLE.config({**TRAJECTORY_TABLE.values(), **LIFT}).reference     # in base x, y, z


def planar_case(plant: dict | None = None, controller: dict | None = None, **run):
    """A paper scenario with the planar arm as plant (``plant``: changes of its description: ``length1``,
    ``m_load``, ...), its described controller (``controller``: the table's values) and the lift projected
    onto its task axes (the scenario's ``reference``)."""
    plant = dict(plant or {})
    d = ARM
    if "length1" in plant:
        d = replace(d, links=(replace(d.links[0], length=plant.pop("length1")), *d.links[1:]))
    d = replace(d, **plant)
    table = described_controller_table(ARM)
    cfg = table.config({**table.values(), "nominal.m_load": 0.0, "integral[2]": True, **(controller or {})})
    base = build_scenario("exp2-integral", "mass", {"t_end": T_END})
    return replace(base, **{"plant": d, "controller": cfg, "q0": Q0, "qd0": (0.0, 0.0), "trajectory": TRAJECTORY,
                            "substeps": 2, **run})


def scalar_loop(sc):
    """The scalar loop of the cores (tests/test_described_loop.py): at each point the plant's state and the
    reference, the controller's torque at them; the plant steps with it and the controller integrates.
    Returns the tip deviation and the torque per point, up to a singular pose (then its error too)."""
    plant = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0, substeps=sc.substeps)
    ctrl = TaskSpaceControllerCore(task_config(sc))
    n = plant.n
    dev, tau, error = [], [], None
    for k in range(sc.n_steps + 1):
        x = plant.x
        p_ref, v_ref, a_ref = sc.reference()(k * sc.h)
        try:
            out = ctrl.output(x[:n], x[n:], p_ref, v_ref, a_ref)
        except SingularPoseError as exc:
            error = exc
            break
        dev.append(tuple(p - r for p, r in zip(plant.tip()[0], p_ref)))
        tau.append(out.tau)
        if k == sc.n_steps:
            break
        plant.step(out.tau, sc.h)
        ctrl.advance(sc.h)
    return np.array(dev), np.array(tau), error


def varied():
    """Cases that differ in the payload, its model, a link's length, the gains and the integral action."""
    return [planar_case(),
            planar_case({"m_load": 3.0, "length1": 0.52}, {"dx_max[1]": 0.005, "u_max[2]": 2.0}),
            planar_case({"m_load": 0.0, "length1": 0.48}, {"integral[1]": True, "K_I[1]": -200.0, "zeta_min": 1.0}),
            planar_case({"m_load": 6.0, "load_model": "weight"}, {"dx_max[2]": 0.02, "tau_max[2]": 20.0}),
            planar_case({"m_load": 12.0}, {"anti_windup": False, "tau_max[2]": 25.0})]


def test_every_planar_case_equals_the_scalar_loop_of_the_cores():
    cases = varied()
    batch = simulate_batch(cases, every=1)
    n, m = ARM.n, ARM.m
    N, K = len(cases), cases[0].n_steps + 1
    assert batch.dev.shape == (N, K, m) and batch.tau.shape == (N, K, n) and batch.plant_saturated.shape == (N, K)
    assert batch.dev_max.shape == batch.dev_final.shape == (N, m) and batch.tau_peak.shape == (N, n)
    assert not batch.failed.any(), batch.reason
    worst, spread = 0.0, []
    for i, sc in enumerate(cases):
        dev, tau, error = scalar_loop(sc)
        assert error is None and dev.shape == (K, m)
        np.testing.assert_allclose(batch.dev[i], dev, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.tau[i], tau, rtol=0, atol=1e-9 * max(1.0, np.abs(tau).max()))
        worst = max(worst, np.abs(batch.dev[i] - dev).max())
        np.testing.assert_allclose(batch.dev_max[i], np.abs(dev).max(axis=0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.dev_final[i], dev[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.tau_peak[i], np.abs(tau).max(axis=0), rtol=1e-12)
        sat = np.any(np.abs(tau) > np.array([j.tau_max for j in sc.plant.joints]), axis=1)
        np.testing.assert_array_equal(batch.plant_saturated[i], sat)
        assert batch.saturation_time[i] == pytest.approx(sat.sum() * sc.h, abs=1e-12)
        spread.append(np.abs(dev).max())
    print(f"largest tip difference batch - scalar loop over {N} planar cases x {K} points: {worst:.3g} m")
    assert max(spread) > 2 * min(spread)          # the cases really differ
    assert batch.saturation_time.max() > 0.0      # and some saturate
    # the lift (0.18 m up) is tracked: within 5 cm throughout, and z (integral action) within 1 mm at the end
    assert TRAJECTORY.evaluate(T_END)[0][2] - TRAJECTORY.evaluate(0.0)[0][2] > 0.15
    assert np.abs(batch.dev[0]).max() < 0.05 and abs(batch.dev_final[0, 1]) < 1e-3


def test_a_plain_controller_config_on_the_chain_batches_as_the_described_one():
    sc = planar_case(t_end=0.3)
    plain = replace(sc, controller=task_config(sc))
    assert isinstance(plain.controller, ControllerConfig)
    a, b = simulate_batch([sc], every=50), simulate_batch([plain], every=50)
    assert np.array_equal(a.dev, b.dev) and np.array_equal(a.tau, b.tau)


def test_a_planar_case_driven_singular_is_flagged_and_the_others_go_on():
    """Case 1 starts with the elbow straight (singular at t = 0), case 2 rejects poses below a manipulability
    the lift passes through (singular mid-run); the scalar loop stops where the batch flags, the others run on."""
    fine = planar_case()
    # the manipulability |sin q2| of the fine run, and a tolerance it falls below after the start
    plant = ArmPlantCore(fine.plant, q0=fine.q0, substeps=fine.substeps)
    ctrl = TaskSpaceControllerCore(task_config(fine))
    w = []
    for k in range(fine.n_steps + 1):
        x = plant.x
        w.append(ChainModel(ARM).manipulability(x[:2]))
        out = ctrl.output(x[:2], x[2:], *fine.reference()(k * fine.h))
        plant.step(out.tau, fine.h)
        ctrl.advance(fine.h)
    w = np.array(w)
    assert w.min() < w[0] - 0.01, "the lift changes the manipulability"
    tol = (w[0] + w.min()) / 2.0
    straight = planar_case(q0=(0.3, 0.0))
    late = planar_case(controller={"singular_tol": tol})
    cases = [fine, straight, late, planar_case({"m_load": 4.0})]
    batch = simulate_batch(cases, every=1)
    np.testing.assert_array_equal(batch.failed, [False, True, True, False])
    assert batch.reason[1] == "singular pose (normalised manipulability below singular_tol) at t = 0 s"
    k = int(np.argmax(w < tol))
    assert 0 < k < fine.n_steps
    assert batch.reason[2] == f"singular pose (normalised manipulability below singular_tol) at t = {k * fine.h:.6g} s"
    assert batch.t_failed[2] == pytest.approx(k * fine.h, abs=1e-15)
    assert np.isnan(batch.t_failed[[0, 3]]).all() and batch.reason[0] == batch.reason[3] == ""
    assert np.isnan(batch.dev[1]).all() and np.isnan(batch.dev[2, k:]).all() and np.isnan(batch.dev_final[1:3]).all()
    assert np.isnan(batch.settling_time[1:3]).all()
    for i in (1, 2):
        dev, _, error = scalar_loop(cases[i])
        assert isinstance(error, SingularPoseError) and len(dev) == (0 if i == 1 else k)
        np.testing.assert_allclose(batch.dev[i, :len(dev)], dev.reshape(-1, 2), rtol=0, atol=1e-12)
    for i in (0, 3):
        dev, _, error = scalar_loop(cases[i])
        assert error is None
        np.testing.assert_allclose(batch.dev[i], dev, rtol=0, atol=1e-12)


def test_sizes_that_do_not_fit_the_arm_are_named():
    sc = planar_case()
    paper = build_scenario("exp2", "mass", {"t_end": T_END})
    with pytest.raises(InvalidParameterError, match=r"the trajectory gives \(2, 2, 2\) coordinates .* the arm has 3 "
                                                    r"task axes"):
        simulate_batch([replace(paper, trajectory=OnAxes(TRAJECTORY, AXES))])
    with pytest.raises(InvalidParameterError, match=r"case 0: qd0 has 3 values, the arm has 2 joints"):
        simulate_batch([replace(sc, qd0=(0.0, 0.0, 0.0))])
    with pytest.raises(InvalidParameterError, match=r"a batch is of one kind of arm: case 0 is ChainDescription, "
                                                    r"case 1 is ArmParams"):
        simulate_batch([sc, replace(paper, trajectory=TRAJECTORY, controller=sc.controller, substeps=2)])
    with pytest.raises(InvalidParameterError, match=r"nominal model has 3 joints and 3 task axes, the plant 2 and 2"):
        simulate_batch([replace(sc, controller=paper.controller)])


# ---------------------------------------------------------------------- ChainBatch against ChainModel
def chain3(m_load: float, model: str, length: float) -> ChainDescription:
    return ChainDescription(
        "planar3", (Link(0.6, 5.0, 0.2, 0.3), Link(length, 2.5), Link(0.3, 1.2, 0.3, 0.0)),
        (Joint(2.0, 90.0), Joint(0.7), Joint(0.1, 30.0)), base_height=0.4, m_load=m_load, load_model=model)


@pytest.mark.parametrize("descriptions", [
    [replace(ARM, m_load=m, load_model=lm, links=(replace(ARM.links[0], length=l1), ARM.links[1]))
     for m, lm, l1 in ((0.0, "mass", 0.5), (2.5, "weight", 0.55), (7.0, "mass", 0.45), (1.0, "mass", 0.6))],
    [chain3(0.8, "mass", 0.45), chain3(3.0, "weight", 0.5), chain3(0.0, "mass", 0.4)],
], ids=["planar2", "planar3"])
def test_chain_batch_equals_chain_model_per_case(descriptions):
    batch = batch_model(descriptions)
    assert isinstance(batch, ChainBatch) and len(batch) == len(descriptions)
    n, N = batch.n, len(descriptions)
    rng = np.random.default_rng(7)
    q, qd, tau = rng.uniform(-2, 2, (n, N)), rng.uniform(-2, 2, (n, N)), rng.uniform(-50, 50, (n, N))
    M = np.array(ChainEquations.mass_matrix(batch, tuple(q)))
    g = np.array(ChainEquations.gravity(batch, tuple(q)))
    c = np.array(ChainEquations.coriolis(batch, tuple(q), tuple(qd)))
    qdd = np.array(batch.joint_acceleration(*q, *qd, *tau))
    qdd_pose = np.array(batch.joint_acceleration(*q, *qd, *tau, batch.pose(tuple(q))))
    P = batch.pose(tuple(q))
    p, v, a0 = (np.array(k) for k in batch.task_kinematics(P, tuple(qd)))
    sat = np.array(batch.saturate(tuple(tau * 3)))
    for i, d in enumerate(descriptions):
        one = ChainModel(d)
        scale = max(1.0, np.abs(one.mass_matrix(q[:, i])).max())
        np.testing.assert_allclose(M[:, :, i], one.mass_matrix(q[:, i]), rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(g[:, i], one.gravity(q[:, i]), rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(one.gravity(q[:, i])).max()))
        np.testing.assert_allclose(c[:, i], one.coriolis(q[:, i], qd[:, i]), rtol=0, atol=1e-12 * scale)
        want = one.forward_dynamics(q[:, i], qd[:, i], tau[:, i])
        np.testing.assert_allclose(qdd[:, i], want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max()))
        assert np.array_equal(qdd_pose[:, i], qdd[:, i])           # the pose passed in: the same arithmetic
        np.testing.assert_allclose(p[:, i], one.tip_position(q[:, i]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.task_position(P), p, rtol=0, atol=0)
        np.testing.assert_allclose(v[:, i], one.tip_velocity(q[:, i], qd[:, i]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(a0[:, i], one.jdot_qd(q[:, i], qd[:, i]), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(sat[:, i], np.clip(3 * tau[:, i], -np.array(one.tau_max), one.tau_max))
    # a singular pose is a mask per case, never raised
    q_sing = q.copy()
    q_sing[1, 1] = 0.0                               # case 1: link 2 in line with link 1
    if n == 3:
        q_sing[2, 1] = 0.0                           # and link 3: the whole chain straight
    mask = batch.check_task_pose(tuple(q_sing), batch.pose(tuple(q_sing)), 1e-3)
    assert mask.tolist() == [i == 1 for i in range(N)]
    with pytest.raises(SingularPoseError, match=r"J has lost rank"):
        ChainModel(descriptions[1]).check_pose(q_sing[:, 1])


def test_a_batch_of_arms_is_of_one_kind_and_one_size():
    three = chain3(0.8, "mass", 0.45)
    with pytest.raises(InvalidParameterError, match=r"a batch of chains needs one number of joints: case 0 "
                                                    r"\('planar2'\) has 2, case 1 \('planar3'\) has 3"):
        ChainBatch([ARM, three])
    with pytest.raises(InvalidParameterError, match=r"a batch needs at least one arm description"):
        ChainBatch([])
    with pytest.raises(InvalidParameterError, match=r"case 1 is ChainDescription"):
        batch_model([ArmParams(), ARM])
    with pytest.raises(InvalidParameterError, match=r"a batch needs at least one arm$"):
        batch_model([])
