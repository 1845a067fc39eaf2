"""The joint-space controllers' generated plain C (fmu_controller.joint_kernel) is the Python core to the bit:
the gains (the PID's worst-case tuning, computed torque's rule, given gains), the law of both kinds with the
reference's inverse kinematics on both elbow branches, the statuses where Python raises, and the integrators;
over random cases and along the joint-pid and computed-torque closed loops."""
import math
import random

import pytest

from arm_app.scenarios import build_scenario
from fmu_common.codegen import STATUS_OK
from fmu_common.errors import InvalidParameterError, SingularPoseError, UnreachablePoseError
from fmu_controller import joint_kernel as jk
from fmu_controller.joint_controller import JointControllerConfig, JointControllerCore
from fmu_plant.arm import COEFFICIENT_PARAMS, ArmParams, coefficient_params
from fmu_plant.plant import ArmPlantCore

from plain_c import Unit, bits
from test_kernel import random_arm


@pytest.fixture(scope="module")
def jpc():
    functions = (jk.gains_function(), jk.output_function(), jk.advance_function())
    return Unit(jk.c_source(prefix="jpc_"), functions, "jpc_")


def c_gains(jpc, cfg: JointControllerConfig):
    nominal = coefficient_params(cfg.nominal)
    return jpc("gains", [nominal[k] for k in COEFFICIENT_PARAMS], cfg.m_load_max, cfg.omega, cfg.zeta,
               float(cfg.elbow == "down"), float(cfg.law == "pid"),
               *([0.0 if g is None else g for g in given] for given in (cfg.kp, cfg.kd, cfg.ki)))


def random_config(r: random.Random, nominal: ArmParams) -> JointControllerConfig:
    def gains():
        return tuple(r.choice((None, None, r.uniform(0.0, 500.0))) for _ in range(3))
    return JointControllerConfig(law=r.choice(("pid", "computed-torque")), elbow=r.choice(("up", "down")),
                                 omega=r.uniform(2.0, 30.0), zeta=r.uniform(0.3, 1.5), m_load_max=r.uniform(0, 40),
                                 kp=gains(), kd=gains(), ki=gains(), integral=tuple(r.random() < 0.5 for _ in range(3)),
                                 feedforward=r.random() < 0.5, anti_windup=r.random() < 0.5,
                                 tau_max=tuple(r.choice((500.0, 1e5, r.uniform(5.0, 200.0))) for _ in range(3)),
                                 singular_tol=r.choice((1e-3, r.uniform(1e-4, 0.1))), nominal=nominal)


def test_the_generated_gains_are_the_configurations(jpc):
    r = random.Random(4)
    for i in range(150):
        cfg = random_config(r, ArmParams() if i == 0 else random_arm(r))
        status, out = c_gains(jpc, cfg)
        assert status == STATUS_OK and bits(out) == bits(sum(cfg.gains(), ())), cfg
    tiny = ArmParams(l2=0.1, l3=0.1, lc2=0.05, lc3=0.05)           # reaches no point of the workspace
    with pytest.raises(InvalidParameterError, match="no point of the tuning workspace is reachable"):
        JointControllerConfig(nominal=tiny)
    bad = JointControllerConfig(law="computed-torque", nominal=tiny)     # computed torque needs no tuning
    assert c_gains(jpc, bad)[0] == STATUS_OK
    nominal = coefficient_params(tiny)
    assert jpc("gains", [nominal[k] for k in COEFFICIENT_PARAMS], bad.m_load_max, bad.omega, bad.zeta, 0.0, 1.0,
               [0.0] * 3, [0.0] * 3, [0.0] * 3)[0] == jk.STATUS_UNTUNABLE


def c_output(jpc, core: JointControllerCore, q, qd, p_ref, v_ref, a_ref):
    cfg, m = core.config, core.model
    return jpc("output", q, qd, p_ref, v_ref, a_ref, core.z, (*core.kp, *core.kd, *core.ki), float(cfg.law == "pid"),
               float(cfg.feedforward), [float(i) for i in cfg.integral], float(cfg.elbow == "down"), cfg.tau_max,
               cfg.singular_tol, m.geometry, m.inertial, m.friction)


def check_sample(jpc, core: JointControllerCore, q, qd, p_ref, v_ref, a_ref, h: float) -> str:
    """One sample through the C and the Python core, to the bit; returns what Python raised ('' for none)."""
    status, out = c_output(jpc, core, q, qd, p_ref, v_ref, a_ref)
    try:
        py = core.output(q, qd, p_ref, v_ref, a_ref)
    except (SingularPoseError, UnreachablePoseError) as exc:
        reference = str(exc).startswith("reference")
        want = jk.STATUS_UNREACHABLE if isinstance(exc, UnreachablePoseError) else \
            jk.STATUS_REFERENCE if reference else jk.STATUS_SINGULAR
        assert status == want and all(math.isnan(v) for v in out), (exc, status)
        return "unreachable" if want == jk.STATUS_UNREACHABLE else "reference" if reference else "singular"
    assert status == STATUS_OK
    want = (*py.tau, *py.e, *py.ed, *py.q_ref, *py.e_q, float(py.saturated))
    assert bits(out) == bits(want), (core.config, q, qd, p_ref)
    status, z = jpc("advance", core.z, py.e_q, float(py.saturated), [float(i) for i in core.config.integral],
                    float(core.config.anti_windup), h)
    core.advance(h)
    assert status == STATUS_OK and bits(z) == bits(core.z)
    return ""


def test_the_generated_law_is_the_cores_for_both_laws_and_branches(jpc):
    r = random.Random(8)
    seen = {}
    for _ in range(100):
        core = JointControllerCore(random_config(r, random_arm(r)))
        core.z = tuple(r.uniform(-0.05, 0.05) for _ in range(3))
        l2, l3 = core.config.nominal.l2, core.config.nominal.l3
        for _ in range(40):
            q = [r.uniform(-math.pi, math.pi) for _ in range(3)]
            if r.random() < 0.05:
                q[2] = 0.0
            qd = tuple(r.uniform(-3.0, 3.0) for _ in range(3))
            reach = r.uniform(0.1, 1.2) * (l2 + l3)
            a, b = r.uniform(-math.pi, math.pi), r.uniform(-1.2, 1.2)
            p_ref = (reach * math.cos(b) * math.cos(a), reach * math.cos(b) * math.sin(a),
                     core.config.nominal.h0 + reach * math.sin(b))
            if r.random() < 0.03:
                p_ref = (0.0, 0.0, p_ref[2])                          # on the waist axis
            v_ref, a_ref = (tuple(r.uniform(-1.0, 1.0) for _ in range(3)) for _ in range(2))
            what = check_sample(jpc, core, tuple(q), qd, p_ref, v_ref, a_ref, r.choice((1e-3, 0.01)))
            key = (core.config.law, core.config.elbow, what)
            seen[key] = seen.get(key, 0) + 1
    for law in ("pid", "computed-torque"):
        for elbow in ("up", "down"):
            assert seen.get((law, elbow, ""), 0) > 100
    assert {what for (_, _, what) in seen} == {"", "singular", "reference", "unreachable"}


@pytest.mark.parametrize("name, controller", [("exp2", "joint-pid"), ("exp1", "joint-pid"),
                                              ("exp2", "computed-torque"), ("exp2-integral", "computed-torque")])
def test_the_generated_law_follows_the_scenarios_closed_loop_to_the_bit(jpc, name, controller):
    sc = build_scenario(name, "mass", {"t_end": 1.0, "controller": controller})
    core = sc.make_controller()
    status, gains = c_gains(jpc, core.config)
    assert status == STATUS_OK and bits(gains) == bits((*core.kp, *core.kd, *core.ki))
    plant = ArmPlantCore(sc.plant, sc.q0, sc.qd0, substeps=sc.substeps)
    for n in range(sc.n_steps):
        x = plant.x
        assert check_sample(jpc, core, x[:3], x[3:], *sc.trajectory.evaluate(n * sc.h), sc.h) == ""
        plant.step(core.last.tau, sc.h)
