"""The task-space controller's and the plant's generated plain C (fmu_controller.law_kernel.c_source,
fmu_plant.kernel.c_source) are the Python cores to the bit: the gains from the configuration, the law in every
mode (feedforward, integral per axis, anti-windup, saturation), the singular-pose status, the integrators'
sample, and the plant's coefficients, RK4 step, tip and saturation; over random cases and along the closed
loops of the scenarios."""
import math
import random

import pytest

from arm_app.scenarios import build_scenario
from fmu_common.codegen import STATUS_INPUT, STATUS_OK
from fmu_common.errors import InvalidParameterError, SingularPoseError
from fmu_controller import law_kernel
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_plant import kernel as plant_kernel
from fmu_plant.arm import COEFFICIENT_PARAMS, ArmModel, ArmParams, coefficient_params
from fmu_plant.plant import ArmPlantCore, rk4_step

from plain_c import Unit, bits
from test_kernel import random_arm, random_case


@pytest.fixture(scope="module")
def tsc():
    functions = (law_kernel.gains_function(), law_kernel.output_function(), law_kernel.advance_function())
    return Unit(law_kernel.c_source(prefix="tsc_"), functions, "tsc_")


@pytest.fixture(scope="module")
def arm():
    functions = (plant_kernel.rk4_function(), plant_kernel.tip_function(), plant_kernel.saturate_function(),
                 plant_kernel.coefficients_function())
    return Unit(plant_kernel.c_source(prefix="arm_"), functions, "arm_")


def c_gains(tsc, cfg: ControllerConfig):
    k_fmi = [0.0 if k is None else k for k in cfg.K_I]
    return tsc("gains", cfg.dx_max, cfg.dv_max, cfg.u_max, cfg.zeta_min, [float(i) for i in cfg.integral], k_fmi)


def random_config(r: random.Random, nominal: ArmParams | None = None) -> dict:
    return dict(dx_max=[r.choice((0.01, r.uniform(1e-3, 0.1))) for _ in range(3)],
                dv_max=[r.choice((math.inf, r.uniform(0.01, 2.0))) for _ in range(3)],
                u_max=[r.uniform(0.2, 5.0) for _ in range(3)], zeta_min=r.choice((0.0, 0.0, r.uniform(0.1, 2.0))),
                integral=[r.random() < 0.5 for _ in range(3)],
                K_I=[r.choice((None, None, -r.uniform(1.0, 400.0))) for _ in range(3)],
                feedforward=r.random() < 0.5, anti_windup=r.random() < 0.5,
                tau_max=[r.choice((500.0, 1e5, r.uniform(5.0, 200.0))) for _ in range(3)],
                singular_tol=r.choice((1e-3, r.uniform(1e-4, 0.2))), nominal=nominal or ArmParams())


def valid_config(r: random.Random, nominal: ArmParams) -> ControllerConfig:
    while True:
        try:
            return ControllerConfig(**random_config(r, nominal))
        except InvalidParameterError:       # a given K_I that destabilises: draw again
            pass


@pytest.mark.parametrize("axis, weights", [
    (0, dict(dx_max=1e300)),                 # 1/dx_max^2 underflows: no position feedback (g_pos = -0.0)
    (1, dict(dx_max=5e-324)),                # 1/dx_max^2 overflows: g_pos = -inf
    (2, dict(u_max=1e-200)),                 # 1/u_max^2 overflows: q/p underflows, g_pos = -0.0
    (1, dict(u_max=1e200, dx_max=1e-200)),   # both beyond the floats
])
def test_a_degenerate_design_is_refused_by_the_configuration_and_by_the_generated_gains(tsc, axis, weights):
    kw = dict(dx_max=[0.01] * 3, dv_max=[math.inf] * 3, u_max=[1.0] * 3, zeta_min=0.0, integral=[True] * 3,
              K_I=[None] * 3)
    for name, v in weights.items():
        kw[name][axis] = v
    with pytest.raises(InvalidParameterError, match=rf"^axis {axis + 1}: dx_max = .* give no usable LQR gains: "
                                                     r"g_pos and g_vel must be finite and < 0"):
        ControllerConfig(**kw)
    bad = tsc("gains", kw["dx_max"], kw["dv_max"], kw["u_max"], 0.0, [1.0] * 3, [0.0] * 3)
    assert bad[0] == law_kernel.STATUS_K_I + 2 * 3 + axis


def test_the_generated_gains_are_the_configurations_and_refuse_what_it_refuses(tsc):
    r = random.Random(5)
    accepted = refused = 0
    for _ in range(3000):
        kw = random_config(r)
        if r.random() < 0.2:                      # a gain the configuration refuses on a random axis
            i = r.randrange(3)
            kw["K_I"][i] = r.choice((r.uniform(0.1, 10.0), -r.uniform(1e5, 1e7)))
        try:
            cfg = ControllerConfig(**kw)
        except InvalidParameterError as exc:
            axis = int(exc.args[0].split("[", 1)[1][0]) - 1
            code = law_kernel.STATUS_K_I + 2 * axis + ("destabilises" in exc.args[0])
            bad = tsc("gains", kw["dx_max"], kw["dv_max"], kw["u_max"], kw["zeta_min"],
                      [float(i) for i in kw["integral"]], [0.0 if k is None else k for k in kw["K_I"]])
            assert bad[0] == code and all(math.isnan(v) for v in bad[1]), (kw, exc)
            refused += 1
            continue
        status, out = c_gains(tsc, cfg)
        want = [v for g in cfg.gains() for v in (g.g_pos, g.g_vel, g.K_I)]
        assert status == STATUS_OK and bits(out) == bits(want), kw
        accepted += 1
    assert accepted > 2000 and refused > 200


def c_output(tsc, core: TaskSpaceControllerCore, q, qd, p_ref, v_ref, a_ref):
    cfg, m = core.config, core.model
    return tsc("output", q, qd, p_ref, v_ref, a_ref, core.z, core.gain_values, float(cfg.feedforward), cfg.tau_max,
               cfg.singular_tol, m.geometry, m.inertial, m.friction)


def check_sample(tsc, core: TaskSpaceControllerCore, q, qd, p_ref, v_ref, a_ref, h: float) -> bool:
    """One sample through the C and the Python core, to the bit; returns whether the pose was singular."""
    status, out = c_output(tsc, core, q, qd, p_ref, v_ref, a_ref)
    try:
        py = core.output(q, qd, p_ref, v_ref, a_ref)
    except SingularPoseError:
        assert status == law_kernel.STATUS_SINGULAR and all(math.isnan(v) for v in out)
        return True
    assert status == STATUS_OK
    assert bits(out) == bits((*py.tau, *py.e, *py.ed, *py.u, float(py.saturated))), (core.config, q, qd)
    status, z = tsc("advance", core.z, py.e, float(py.saturated), core.gain_values, float(core.config.anti_windup), h)
    core.advance(h)
    assert status == STATUS_OK and bits(z) == bits(core.z)
    return False


def test_the_generated_law_and_integrators_are_the_cores_in_every_mode(tsc):
    r = random.Random(11)
    samples = singular = 0
    modes = set()
    for _ in range(400):
        core = TaskSpaceControllerCore(valid_config(r, random_arm(r)))
        core.z = tuple(r.uniform(-0.05, 0.05) for _ in range(3))
        for _ in range(30):
            x, _, h, _ = random_case(r)
            q, qd = list(x[:3]), x[3:]
            if r.random() < 0.05:
                q[2] = r.choice((0.0, math.pi, 1e-5))                 # a straight or folded elbow
            p_ref = tuple(r.uniform(-1.5, 1.5) for _ in range(3))
            v_ref, a_ref = (tuple(r.uniform(-2.0, 2.0) for _ in range(3)) for _ in range(2))
            singular += check_sample(tsc, core, tuple(q), qd, p_ref, v_ref, a_ref, h)
            samples += 1
            cfg = core.config
            if core.last is not None:
                modes.add((cfg.feedforward, cfg.anti_windup, core.last.saturated, any(cfg.integral)))
    assert samples == 12000 and 100 < singular < 2000
    assert len(modes) == 16                               # every combination of the modes was compared


@pytest.mark.parametrize("name, overrides", [
    ("exp1", {}), ("exp2", {}), ("exp2-integral", {}),
    ("exp2-integral", {"controller.tau_max": [120.0, 300.0, 150.0], "controller.anti_windup": False}),
    ("exp2", {"controller.feedforward": False, "plant.m_load": 12.0}),
])
def test_the_generated_law_follows_the_scenarios_closed_loop_to_the_bit(tsc, name, overrides):
    sc = build_scenario(name, "mass", {"t_end": 1.0, **overrides})
    core = sc.make_controller()
    plant = ArmPlantCore(sc.plant, sc.q0, sc.qd0, substeps=sc.substeps)
    saturated = 0
    for n in range(sc.n_steps):
        t = n * sc.h
        x = plant.x
        p_ref, v_ref, a_ref = sc.trajectory.evaluate(t)
        check_sample(tsc, core, x[:3], x[3:], p_ref, v_ref, a_ref, sc.h)
        saturated += core.last.saturated
        plant.step(core.last.tau, sc.h)
    if "controller.tau_max" in overrides:
        assert saturated > 10


def test_a_non_finite_input_is_a_status(tsc):
    core = TaskSpaceControllerCore()
    q = (0.0, 0.5, -1.0)
    assert c_output(tsc, core, q, (math.nan, 0.0, 0.0), (0.8, 0.0, 0.6), (0.0,) * 3, (0.0,) * 3)[0] == STATUS_INPUT


def test_the_generated_plant_functions_are_the_plants_to_the_bit(arm):
    r = random.Random(2)
    for _ in range(300):
        params = random_arm(r).with_updates(tau_max=tuple(r.uniform(1.0, 600.0) for _ in range(3)))
        model = ArmModel(params)
        values = coefficient_params(params)
        status, packed = arm("coefficients", [values[k] for k in COEFFICIENT_PARAMS],
                             1.0 if params.load_model == "mass" else 0.0)
        assert status == STATUS_OK and bits(packed) == bits((*model.geometry, *model.inertial, *model.friction))
        for _ in range(20):
            x, tau, dt, n = random_case(r)
            assert arm("rk4_step", x, tau, dt, n, model.inertial, model.friction) == (
                STATUS_OK, rk4_step(model, x, tau, dt, n))
            status, pv = arm("tip", x, model.geometry)
            p, v = model.tip(*x)
            assert status == STATUS_OK and bits(pv) == bits((*p, *v))
            status, sat = arm("saturate", tau, params.tau_max)
            assert status == STATUS_OK and bits(sat) == bits(model.saturate(tau))
            assert bits(arm("saturate", [-m for m in params.tau_max], params.tau_max)[1]) == bits(
                model.saturate([-m for m in params.tau_max]))


def test_the_generated_plant_follows_the_plant_core_along_exp2(arm):
    sc = build_scenario("exp2", "weight", {"t_end": 0.5, "plant.m_load": 7.5, "substeps": 3})
    core = sc.make_controller()
    plant = ArmPlantCore(sc.plant, sc.q0, sc.qd0, substeps=sc.substeps)
    m = plant.model
    for n in range(sc.n_steps):
        out = core.output(plant.x[:3], plant.x[3:], *sc.trajectory.evaluate(n * sc.h))
        core.advance(sc.h)
        status, applied = arm("saturate", out.tau, m.tau_max)
        status, x = arm("rk4_step", plant.x, applied, sc.h, sc.substeps, m.inertial, m.friction)
        plant.step(out.tau, sc.h)
        assert status == STATUS_OK and bits(x) == bits(plant.x)
