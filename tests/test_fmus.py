"""The FMUs: conformance, equality with the pure cores, FMU state, bad input, refused calls and
recovery, and their declarations (start values, dependencies, units)."""
import math
import re
from pathlib import Path

import glue_state
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from arm_app.direct import simulate_direct
from cosim.fmu import FMICallException, FmuUnit, UnknownVariableError
from arm_app.scenarios import build_scenario
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_plant.arm import ArmParams
from fmu_controller.parameters import CONTROLLER_TABLE
from fmu_plant.parameters import PLANT_TABLE, PlantConfig

IDX = (1, 2, 3)
Q = [f"q[{i}]" for i in IDX]
QD = [f"qd[{i}]" for i in IDX]
P = [f"p[{i}]" for i in IDX]
V = [f"v[{i}]" for i in IDX]
TAU = [f"tau[{i}]" for i in IDX]
REFS = [f"{k}[{i}]" for k in ("p_ref", "v_ref", "a_ref") for i in IDX]


@pytest.mark.parametrize("name", ["ArmPlant", "TaskSpaceController", "TaskTrajectory"])
def test_validate_fmu_finds_no_problems(fmus, name):
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", ["ArmPlant", "TaskSpaceController", "TaskTrajectory"])
def test_every_real_has_a_unit_or_is_dimensionless_and_a_description(fmus, name):
    from fmpy import read_model_description

    md = read_model_description(str(fmus[name]))
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    assert md.defaultExperiment is not None and float(md.defaultExperiment.stepSize) == 1e-3
    deps = {v.name: [d.name for d in (u.dependencies or [])] for u in md.outputs for v in [u.variable]}
    if name == "TaskSpaceController":
        assert set(deps["tau[2]"]) == set(Q + QD + REFS)
    else:
        assert all(d == [] for d in deps.values())
    assert {u.variable.name for u in md.initialUnknowns} == {u.variable.name for u in md.outputs}


def plant_parameters(sc):
    return PLANT_TABLE.values(PlantConfig(arm=sc.plant, q0=sc.q0, qd0=sc.qd0, substeps=sc.substeps))


@pytest.mark.parametrize("payload", ["mass", "weight"])
def test_plant_fmu_replays_the_direct_simulation(fmus, payload):
    sc = build_scenario("exp2-integral", payload, {"t_end": 1.0})
    ref = simulate_direct(sc)
    tau = np.column_stack([ref[f"controller.tau[{i}]"] for i in IDX])
    with FmuUnit(fmus["ArmPlant"], "plant") as plant:
        plant.initialize(0.0, sc.t_end, plant_parameters(sc))
        err = 0.0
        for n in range(sc.n_steps + 1):
            out = plant.get(Q + QD + P)
            want = [ref[f"plant.{k}"][n] for k in Q + QD + P]
            err = max(err, max(abs(a - b) for a, b in zip(out, want)))
            if n < sc.n_steps:
                plant.set(dict(zip(TAU, tau[n])))
                plant.step(n * sc.h, sc.h)
        assert err <= 1e-12
        # the tip velocity output is J(q) qd of the core model
        from fmu_plant.arm import ArmModel
        arm = ArmModel(sc.plant)
        x = plant.get(Q + QD)
        np.testing.assert_allclose(plant.get(V), arm.jacobian(x[:3]) @ x[3:], rtol=0, atol=1e-12)


def test_controller_fmu_equals_core_law(fmus):
    rng = np.random.default_rng(3)
    cfg = ControllerConfig(integral=(True, False, True), K_I=(None, None, -350.0), feedforward=True,
                           dv_max=(math.inf, 0.5, math.inf), nominal=ArmParams(m2=27.0, lc3=0.35))
    core = TaskSpaceControllerCore(cfg)
    # the FMU's inertia parameters do not follow m2 (ArmParams' slender-rod default does): give all
    pars = CONTROLLER_TABLE.values(cfg)
    with FmuUnit(fmus["TaskSpaceController"], "ctrl") as ctrl:
        ctrl.initialize(0.0, 1.0, pars)
        worst = 0.0
        for n in range(200):
            q = arm_pose(rng)
            inputs = dict(zip(Q + QD + REFS, [*q, *rng.uniform(-1, 1, 3), *rng.uniform(0.3, 1.2, 3),
                                              *rng.uniform(-0.5, 0.5, 6)]))
            ctrl.set(inputs)
            got = ctrl.get(TAU + [f"e[{i}]" for i in IDX] + [f"u[{i}]" for i in IDX])
            out = core.output(*(np.array([inputs[k] for k in grp]) for grp in
                                (Q, QD, REFS[:3], REFS[3:6], REFS[6:])))
            want = [*out.tau, *out.e, *out.u]
            worst = max(worst, max(abs(a - b) / max(1.0, abs(b)) for a, b in zip(got, want)))
            ctrl.step(n * 1e-3, 1e-3)
            core.advance(1e-3)
        assert worst <= 1e-12
        assert core.z[0] != 0.0 and core.z[1] == 0.0  # the integral state was exercised


def arm_pose(rng):
    """A random pose away from the singularities."""
    while True:
        q = rng.uniform([-np.pi, -1.2, -2.8], [np.pi, 1.4, -0.3])
        r = 0.8 * np.cos(q[1]) + 0.8 * np.cos(q[1] + q[2])
        if abs(r) > 0.1:
            return q


@pytest.mark.parametrize("scenario", ["exp1", "exp2"])
def test_trajectory_fmu_equals_core(fmus, scenario):
    sc = build_scenario(scenario, "mass")
    with FmuUnit(fmus["TaskTrajectory"], "traj") as traj:
        traj.initialize(0.0, sc.t_end, {"scenario": int(scenario[-1])})     # 1: exp1, 2: exp2
        for n in range(sc.n_steps + 1):
            p, v, a = sc.trajectory.evaluate(n * sc.h)
            assert traj.get(REFS) == [*p, *v, *a]
            if n < sc.n_steps:
                traj.step(n * sc.h, sc.h)


def test_trajectory_geometry_is_a_parameter(fmus):
    with FmuUnit(fmus["TaskTrajectory"], "traj") as traj:
        traj.initialize(0.0, 5.0, {"scenario": 1, "square.side": 0.2, "square.x0": 0.9})
        for n in range(700):
            traj.step(n * 1e-3, 1e-3)
        core = build_scenario("exp1", "mass", {"trajectory.square.side": 0.2, "trajectory.square.x0": 0.9}).trajectory
        p, v, a = core.evaluate(700 * 1e-3)   # t = t0 + n h, as the FMU counts
        assert traj.get(REFS) == [*p, *v, *a]


# ---------------------------------------------------------------------------- closed loop helper
def closed_loop(units, n0, n1, h=1e-3):
    """Gauss-Seidel steps n0..n1-1 of trajectory -> controller -> plant (for state tests)."""
    plant, ctrl, traj = units
    for n in range(n0, n1):
        ctrl.set(dict(zip(Q + QD, plant.get(Q + QD))))
        ctrl.set(dict(zip(REFS, traj.get(REFS))))
        plant.set(dict(zip(TAU, ctrl.get(TAU))))
        for u in units:
            u.step(n * h, h)
    return plant.get(Q + QD + P) + ctrl.get(TAU)


def open_loop_units(fmus, tag=""):
    sc = build_scenario("exp2-integral", "mass")
    plant = FmuUnit(fmus["ArmPlant"], "plant" + tag)
    ctrl = FmuUnit(fmus["TaskSpaceController"], "ctrl" + tag)
    traj = FmuUnit(fmus["TaskTrajectory"], "traj" + tag)
    plant.initialize(0.0, 4.0, plant_parameters(sc))
    ctrl.initialize(0.0, 4.0, {"integral[3]": True, "K_I[3]": -350.0, "feedforward": True})
    traj.initialize(0.0, 4.0, {"scenario": 2})
    return plant, ctrl, traj


def close_all(units):
    for u in units:
        u.close()


def test_closed_loop_of_three_fmus_equals_direct_simulation(fmus):
    units = open_loop_units(fmus)
    try:
        end = closed_loop(units, 0, 500)
    finally:
        close_all(units)
    ref = simulate_direct(build_scenario("exp2-integral", "mass", {"t_end": 0.5}))
    want = [ref[f"plant.{k}"][-1] for k in Q + QD + P]
    assert max(abs(a - b) for a, b in zip(end[:9], want)) <= 1e-12


def test_get_set_state_reproduces_to_the_bit(fmus):
    units = open_loop_units(fmus)
    try:
        closed_loop(units, 0, 300)
        states = [u.get_state() for u in units]
        first = closed_loop(units, 300, 600)
        for u, s in zip(units, states):
            u.set_state(s)
        again = closed_loop(units, 300, 600)
        assert first == again                 # identical to the bit
        for u, s in zip(units, states):
            u.free_state(s)
    finally:
        close_all(units)


def test_serialized_state_restores_in_a_fresh_instance(fmus):
    units = open_loop_units(fmus, "a")
    try:
        closed_loop(units, 0, 400)
        blobs = []
        for u in units:
            s = u.get_state()
            blobs.append(u.serialize_state(s))
            u.free_state(s)
        first = closed_loop(units, 400, 700)
    finally:
        close_all(units)
    fresh = open_loop_units(fmus, "b")
    try:
        for u, b in zip(fresh, blobs):
            s = u.deserialize_state(b)
            u.set_state(s)
            u.free_state(s)
        assert closed_loop(fresh, 400, 700) == first
    finally:
        close_all(fresh)


def test_reset_returns_to_the_start_and_instances_are_independent(fmus):
    a = open_loop_units(fmus, "1")
    b = open_loop_units(fmus, "2")
    try:
        start = a[0].get(Q + QD)
        closed_loop(a, 0, 200)
        assert b[0].get(Q + QD) == start           # b untouched by a's steps
        ref = closed_loop(b, 0, 200)
        for u in a:
            u.reset()
        sc = build_scenario("exp2-integral", "mass")
        a[0].initialize(0.0, 4.0, plant_parameters(sc))
        a[1].initialize(0.0, 4.0, {"integral[3]": True, "K_I[3]": -350.0, "feedforward": True})
        a[2].initialize(0.0, 4.0, {"scenario": 2})
        assert a[0].get(Q + QD) == start
        assert closed_loop(a, 0, 200) == ref
    finally:
        close_all(a)
        close_all(b)


# ---------------------------------------------------------------------------- bad input
ERROR = r"status 3 \(error\)"
DISCARD = r"status 2 \(discard\)"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_with_a_named_message(fmus, bad):
    with FmuUnit(fmus["ArmPlant"], "plant", logging_on=False) as plant:
        plant.initialize(0.0, 1.0)
        with pytest.raises(FMICallException, match=r"fmi2SetReal failed with status 3 \(error\)"):
            plant.set({"tau[2]": bad})
        assert f"fmi2SetReal: tau[2] = {bad!r} is not finite" in plant.errors()[-1]
        plant.step(0.0, 1e-3)                               # nothing was stored: the run goes on
        assert all(math.isfinite(x) for x in plant.get(Q + QD + P))
    with FmuUnit(fmus["TaskSpaceController"], "ctrl", logging_on=False) as ctrl:
        ctrl.initialize(0.0, 1.0)
        with pytest.raises(FMICallException, match=ERROR):
            ctrl.set({"qd[3]": bad})
        assert f"qd[3] = {bad!r} is not finite" in ctrl.errors()[-1]
        assert all(math.isfinite(x) for x in ctrl.get(TAU))
        ctrl.step(0.0, 1e-3)


@pytest.mark.parametrize("fmu, pars, match", [
    ("ArmPlant", {"m2": -1.0}, r"fmi2SetReal: m2 = -1 is below its minimum \(exclusive\) 0"),
    ("ArmPlant", {"l3": 0.0}, r"fmi2SetReal: l3 = 0 is below its minimum \(exclusive\) 0"),
    ("ArmPlant", {"load_model": 3}, r"fmi2SetInteger: load_model = 3 is outside its range \[1, 2\]"),
    ("ArmPlant", {"lc3": 0.9}, r"invalid parameters of u: lc3 must lie on the link, in \[0, l3 = 0\.8\] m, got 0\.9: "
                               r"fmi2ExitInitializationMode refused, the instance stays in initialization mode"),
    ("TaskSpaceController", {"nominal.m3": -5.0}, r"nominal\.m3 = -5 is below its minimum \(exclusive\) 0"),
    ("TaskSpaceController", {"integral[3]": True, "K_I[3]": 350.0}, r"K_I\[3\] = 350 is above its maximum 0"),
    ("TaskTrajectory", {"scenario": 9}, r"fmi2SetInteger: scenario = 9 is outside its range \[1, 2\]"),
    ("TaskTrajectory", {"lift.t_acc": 0.0}, r"lift\.t_acc = 0 is below its minimum \(exclusive\) 0"),
])
def test_invalid_parameters_are_refused_naming_the_value(fmus, fmu, pars, match):
    with FmuUnit(fmus[fmu], "u", logging_on=False) as unit:
        with pytest.raises(FMICallException, match=ERROR):
            unit.initialize(0.0, 1.0, pars)
        assert re.search(match, unit.errors()[-1]), unit.messages
        with pytest.raises(FMICallException, match=ERROR):  # not initialised: no step
            unit.step(0.0, 1e-3)
        assert "fmi2DoStep: not allowed in state" in unit.errors()[-1]


def test_parameters_refused_at_initialisation_can_be_set_again(fmus):
    """fmi2ExitInitializationMode refused (the parameters give no model) changes nothing: valid ones are set
    and the call repeated, and the run equals one that had them from the start."""
    with FmuUnit(fmus["ArmPlant"], "a", logging_on=False) as a, FmuUnit(fmus["ArmPlant"], "b") as b:
        a.fmu.setupExperiment(startTime=0.0, stopTime=1.0)
        a.fmu.enterInitializationMode()
        a.set({"lc3": 0.9})
        with pytest.raises(FMICallException, match=ERROR):
            a.fmu.exitInitializationMode()
        a.set({"lc3": 0.4})
        a.fmu.exitInitializationMode()
        b.initialize(0.0, 1.0)
        for u in (a, b):
            u.step(0.0, 1e-3)
        assert a.get(Q + QD + P) == b.get(Q + QD + P)


def test_singular_pose_is_reported_not_nan(fmus):
    with FmuUnit(fmus["TaskSpaceController"], "ctrl", logging_on=False) as ctrl:
        ctrl.initialize(0.0, 1.0)
        ctrl.set({"q[1]": 0.0, "q[2]": 0.4, "q[3]": 0.0})
        tau = ctrl.get(TAU)                                    # the last valid values, with a warning
        assert all(math.isfinite(x) for x in tau)
        assert any(s == "warning" and "elbow straight or folded" in m and "q = (0, 0.4, 0) rad" in m
                   for s, _, m in ctrl.messages)
        with pytest.raises(FMICallException, match=DISCARD):
            ctrl.step(0.0, 1e-3)


def test_wrong_communication_point_and_step_size(fmus):
    with FmuUnit(fmus["ArmPlant"], "plant", logging_on=False) as plant:
        plant.initialize(0.0, 1.0)
        plant.step(0.0, 1e-3)
        with pytest.raises(FMICallException, match=ERROR):
            plant.step(0.5, 1e-3)
        assert "fmi2DoStep: currentCommunicationPoint = 0.5, but plant is at time 0.001" in plant.errors()[-1]
        for h in (0.0, -1e-3):
            with pytest.raises(FMICallException, match=ERROR):
                plant.step(1e-3, h)
            assert f"communicationStepSize = {h:g} must be > 0 and finite" in plant.errors()[-1]
        with pytest.raises(FMICallException, match=ERROR):
            plant.step(1e-3, 2.0)
        assert "goes past the stop time 1 (fmi2SetupExperiment)" in plant.errors()[-1]
        plant.step(1e-3, 1e-3)   # a rejected call leaves the instance usable


def test_unknown_variable_names_the_unit(fmus):
    with FmuUnit(fmus["ArmPlant"], "plant") as plant:
        with pytest.raises(UnknownVariableError, match=r"plant: no variable 'torque\[1\]' in ArmPlant\.fmu"):
            plant.set({"torque[1]": 1.0})


# ---------------------------------------------------------------------------- refused calls and recovery
def test_refused_input_is_not_stored_and_the_run_goes_on(fmus):
    with FmuUnit(fmus["ArmPlant"], "a") as a, FmuUnit(fmus["ArmPlant"], "b") as b:
        for u in (a, b):
            u.initialize(0.0, 1.0)
            u.set({"tau[2]": 10.0})
            u.step(0.0, 1e-3)
        with pytest.raises(FMICallException, match=ERROR):
            a.set({"tau[1]": 3.0, "tau[2]": math.nan})   # one bad value: nothing of the call is stored
        assert re.search(r"fmi2SetReal: tau\[2\] = nan is not finite \(value reference \d+, vr\[1\]\); nothing set",
                         a.errors()[-1])
        assert a.get(["tau[1]", "tau[2]"]) == [0.0, 10.0]
        for u in (a, b):
            u.step(1e-3, 1e-3)
        assert a.get(Q + QD + P) == b.get(Q + QD + P)


def test_do_step_before_initialisation_is_refused_and_the_instance_stays_usable(fmus):
    with FmuUnit(fmus["ArmPlant"], "a") as a, FmuUnit(fmus["ArmPlant"], "b") as b:
        a.fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException, match=ERROR):
            a.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert re.search(r"fmi2DoStep: not allowed in state instantiated of a \(allowed in: step complete\)",
                         a.errors()[-1])
        a.fmu.enterInitializationMode()
        a.fmu.exitInitializationMode()
        a.time = 0.0
        b.initialize(0.0, 1.0)
        for u in (a, b):
            u.set({"tau[1]": 50.0})
            u.step(0.0, 1e-3)
        assert a.get(Q + QD) == b.get(Q + QD)


@pytest.mark.parametrize("fmu, name, value, start", [
    ("ArmPlant", "m2", 30.0, 25.0),                       # (m_load is tunable: tests/test_events.py)
    ("TaskSpaceController", "nominal.m2", 30.0, 25.0),
    ("TaskTrajectory", "lift.z0", 0.9, 0.6),
    ("TaskTrajectory", "scenario", 1, 2),
])
def test_fixed_parameter_after_initialisation_is_refused_and_not_saved_in_the_state(fmus, fmu, name, value, start):
    with FmuUnit(fmus[fmu], "u") as u:
        u.initialize(0.0, 1.0)
        with pytest.raises(FMICallException, match=ERROR):
            u.set({name: value})
        assert f"{name} (value reference" in u.errors()[-1]
        assert "is a fixed parameter: it can be set only before fmi2ExitInitializationMode" in u.errors()[-1]
        assert u.get([name]) == [start]
        u.step(0.0, 1e-3)                                 # refused: the run goes on
        blob = u.serialize_state(u.get_state())
    with FmuUnit(fmus[fmu], "fresh") as fresh:
        fresh.initialize(0.0, 1.0)
        fresh.set_state(fresh.deserialize_state(blob))
        assert fresh.errors() == []
        assert fresh.get([name]) == [start]


def test_an_integer_set_with_set_real_is_refused_not_fatal(fmus):
    """cofmupy sets every parameter with fmi2SetReal: substeps (Integer) was fmi2Fatal, then a crash."""
    with FmuUnit(fmus["ArmPlant"], "plant") as plant:
        with pytest.raises(FMICallException, match=ERROR):
            plant.fmu.setReal([plant.variable("substeps").valueReference], [4.0])
        assert re.search(r"fmi2SetReal: substeps \(value reference \d+\) is an Integer variable, not a Real",
                         plant.errors()[-1])
        plant.initialize(0.0, 1.0)
        assert plant.get(["substeps"]) == [1]
        plant.step(0.0, 1e-3)


def test_substeps_has_an_upper_bound(fmus):
    with FmuUnit(fmus["ArmPlant"], "plant") as plant:
        with pytest.raises(FMICallException, match=ERROR):
            plant.initialize(0.0, 1.0, {"substeps": 1001})
        assert "substeps = 1001 is outside its range [1, 1000]" in plant.errors()[-1]


def test_a_gain_of_the_other_joint_law_is_refused(fmus):
    with FmuUnit(fmus["JointPidController"], "c") as c:
        with pytest.raises(FMICallException, match=ERROR):
            c.initialize(0.0, 1.0, {"law": 1, "ct.kp[2]": 25.0})
        assert "ct.kp[2] = 25.0 has no effect with law = 'pid' (it uses kp)" in c.errors()[-1]


def test_singular_pose_discards_while_it_lasts_and_the_integral_is_held(fmus):
    """A discarded step leaves the FMU at the time it was asked to leave (FMI 2.0: step failed); the host
    restores the state it saved before the step and goes on."""
    h = 1e-3
    pars = {"integral[3]": True, "K_I[3]": -350.0}
    regular = {"q[1]": 0.1, "q[2]": 0.7, "q[3]": -2.0, "p_ref[1]": 0.8, "p_ref[2]": 0.05, "p_ref[3]": 0.65}
    with FmuUnit(fmus["TaskSpaceController"], "a", ) as a, FmuUnit(fmus["TaskSpaceController"], "b") as b:
        for u in (a, b):
            u.initialize(0.0, 1.0, pars)
            for n in range(5):
                u.set(regular)
                u.get(TAU)
                u.step(n * h, h)
        saved = a.get_state()
        a.set({"q[3]": 0.0})                                   # elbow straight: singular
        with pytest.raises(FMICallException, match=DISCARD):
            a.step(5 * h, h)
        assert "elbow straight or folded" in a.errors()[-1] and "time stays 0.005" in a.errors()[-1]
        with pytest.raises(FMICallException, match=ERROR):   # step failed: no step until a state is restored
            a.step(5 * h, h)
        a.set_state(saved)
        a.free_state(saved)
        for u in (a, b):                                       # regular again: a goes on where it stopped
            u.set(regular)
            u.step(5 * h, h)
            u.step(6 * h, h)
        assert a.get(TAU + [f"e[{i}]" for i in IDX]) == b.get(TAU + [f"e[{i}]" for i in IDX])


def test_a_state_of_another_fmu_or_a_corrupted_blob_is_refused(fmus):
    with FmuUnit(fmus["ArmPlant"], "plant") as plant, FmuUnit(fmus["TaskSpaceController"], "ctrl") as ctrl:
        plant.initialize(0.0, 1.0)
        ctrl.initialize(0.0, 1.0)
        plant.step(0.0, 1e-3)
        before = plant.get(Q + QD)
        s = ctrl.get_state()
        with pytest.raises(FMICallException, match=ERROR):
            plant.set_state(s)
        assert "fmi2SetFMUstate" in plant.errors()[-1]
        ctrl.free_state(s)
        own = plant.get_state()
        blob = plant.serialize_state(own)
        plant.free_state(own)
        for bad, why in [(blob[: len(blob) // 2], "truncated"), (b"", "0 bytes that are not a serialised FMU state"),
                         (blob[:-3] + b"9}}", "does not match its checksum"),
                         (ctrl.serialize_state(ctrl.get_state()), "the state belongs to TaskSpaceController")]:
            with pytest.raises(FMICallException, match=ERROR):
                plant.deserialize_state(bad)
            assert why in plant.errors()[-1] and "fmi2DeSerializeFMUstate: refused" in plant.errors()[-1]
        assert plant.get(Q + QD) == before
        plant.step(1e-3, 1e-3)


def _restore_resealed(unit, edit) -> None:
    """Restore into ``unit`` its own current state with the JSON content changed by ``edit(content)``, the
    slave's digest and the glue's checksum recomputed; raises FMICallException if it is refused."""
    own = unit.get_state()
    head, payload = glue_state.split(unit.serialize_state(own))
    unit.free_state(own)
    fields, content = glue_state.python_content(payload)
    edit(content)
    state = unit.deserialize_state(glue_state.seal(head, glue_state.python_payload(fields, content)))
    try:
        unit.set_state(state)
    finally:
        unit.free_state(state)


@pytest.mark.parametrize("field, value, why", [
    ("last_outputs", 10**400, "the state is invalid: ValueError: last_outputs do not match this FMU's outputs"),
    ("time", 10**400, "the state is invalid: OverflowError: int too large to convert to float"),
    ("values", 10**400, "the state is invalid: q[1] = 100000...(401 characters) is not a Real: no double holds it"),
    ("steps", 10**400, "the state is invalid: ValueError: steps = 100000...(401 characters), uniform = True"),
    ("steps", 2**40, "the state is invalid: ValueError: time = 0.001 is not start_time + steps * last_h = 0.0 + "
                     "1099511627776 * 0.001")])
def test_a_resealed_state_with_an_int_no_double_holds_is_refused(fmus, field, value, why):
    """A state whose digests were recomputed over content with a number where another belongs: refused with
    fmi2Error, naming why, and nothing restored (a last output kept as an int no double holds would reach
    pythonfmu's C++, which cannot convert it; a step count out of line with the time would move the time of
    the next doStep)."""
    with FmuUnit(fmus["TaskSpaceController"], "ctrl") as ctrl:
        ctrl.initialize(0.0, 1.0)
        ctrl.step(0.0, 1e-3)
        before = ctrl.get(["tau[1]", "tau[2]", "tau[3]"])

        def edit(content):
            target, key = {"last_outputs": (content["last_outputs"], "tau[1]"), "time": (content, "time"),
                           "steps": (content, "steps"), "values": (content["values"], "q[1]")}[field]
            target[key] = value
        with pytest.raises(FMICallException, match=ERROR):
            _restore_resealed(ctrl, edit)
        assert why in ctrl.errors()[-1] and "fmi2SetFMUstate refused" in ctrl.errors()[-1]
        assert ctrl.get(["tau[1]", "tau[2]", "tau[3]"]) == before
        ctrl.step(1e-3, 1e-3)


def test_a_resealed_state_with_an_integer_out_of_32_bits_or_a_string_for_an_integer_is_refused(fmus):
    with FmuUnit(fmus["ArmPlant"], "plant") as plant:
        for value in (2**31, -2**31 - 1, 2**40):
            with pytest.raises(FMICallException, match=ERROR):
                _restore_resealed(plant, lambda content, v=value: content["values"].__setitem__("substeps", v))
            assert (f"the state is invalid: substeps = {value} is outside the 32-bit range of an Integer"
                    in plant.errors()[-1])
        with pytest.raises(FMICallException, match=ERROR):   # a selection is an Integer (1 mass, 2 weight)
            _restore_resealed(plant, lambda content: content["values"].__setitem__("load_model", "\ud800"))
        assert "load_model = '\\ud800' is not an Integer" in plant.errors()[-1]
        plant.initialize(0.0, 1.0)
        assert plant.get(["load_model"]) == [1]
        plant.step(0.0, 1e-3)


# ---------------------------------------------------------------------------- declarations
def _slave(cls):
    return cls(instance_name="doc")


@pytest.mark.parametrize("name", ["ArmPlant", "PinocchioArmPlant", "TaskSpaceController", "TaskTrajectory",
                                  "JointPidController"])
def test_each_output_is_the_value_of_its_name(name):
    """A slave's outputs are one tuple in the order of its output variables: each entry is the core's value of
    the variable of that name (a slave whose tuple followed another order would swap outputs silently)."""
    from study.docgen import slave_classes

    classes = slave_classes()
    if name not in classes:
        pytest.skip("pin (Pinocchio) is not installed")
    slave = _slave(classes[name])
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.do_step(0.0, 1e-3)
    core = slave.core
    if name.endswith("Plant"):
        x = core.x
        p, v = core.tip() if name == "ArmPlant" else core.dynamics.tip(x[:3], x[3:])
        expected = dict(q=x[:3], qd=x[3:], p=p, v=v)
    elif name == "TaskTrajectory":
        expected = dict(zip(("p_ref", "v_ref", "a_ref"), core.evaluate(slave.time)))
    else:
        out = core.evaluate(*(slave.vector(base) for base in slave.INPUTS))
        expected = {base: getattr(out, base) for base in slave.OUTPUTS}
        if name == "TaskSpaceController":
            expected["m_load_hat"] = (out.m_load_hat,)
            expected["load_com_hat"] = out.com_hat
            expected["torque_limited"] = (out.limited,)
    by_name = {f"{base}[{i + 1}]" if len(values) == 3 else base: x
               for base, values in expected.items() for i, x in enumerate(values)}
    assert sorted(by_name) == sorted(v.name for v in slave.VARIABLES if v.causality == "output")
    flags = [vr for vr, v in enumerate(slave.VARIABLES) if v.causality == "output" and v.kind is bool]
    assert slave.get_boolean(flags) == [by_name[slave.VARIABLES[vr].name] for vr in flags]
    names = [v.name for v in slave.VARIABLES if v.causality == "output" and v.kind is float]
    outputs = [vr for vr, v in enumerate(slave.VARIABLES) if v.causality == "output" and v.kind is float]
    assert slave.get_real(outputs) == [by_name[n] for n in names]                 # all of them, in order
    assert slave.get_real(outputs[::-1]) == [by_name[n] for n in names][::-1]
    reals = [vr for vr, v in enumerate(slave.VARIABLES) if v.kind is float]
    assert slave.get_real(reals) == [by_name[v.name] if v.causality == "output" else slave.values[v.name]
                                     for v in map(slave.VARIABLES.__getitem__, reals)]


@pytest.mark.parametrize("name", ["ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController"])
def test_start_values_round_trip_exactly(fmus, name):
    from fmpy import read_model_description

    from study.docgen import slave_classes

    values = _slave(slave_classes()[name]).values
    for v in read_model_description(str(fmus[name])).modelVariables:
        if v.causality != "output":
            want = values[v.name]
            got = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true", "String": str}[v.type](v.start)
            assert got == want and type(got) is type(want), v.name


def test_controller_inputs_start_at_the_plants_start(fmus):
    from fmpy import read_model_description

    plant = {v.name: v.start for v in read_model_description(str(fmus["ArmPlant"])).modelVariables}
    assert plant["q0[3]"] == "-2.0586714743351897"
    for fmu in ("TaskSpaceController", "JointPidController"):
        md = {v.name: v.start for v in read_model_description(str(fmus[fmu])).modelVariables}
        assert [md[f"q[{i}]"] for i in IDX] == [plant[f"q0[{i}]"] for i in IDX]
        with FmuUnit(fmus[fmu], "c") as c:                     # a host that applies only the start values
            c.initialize(0.0, 1.0)
            e = c.get([f"e[{i}]" for i in IDX])
            assert max(abs(x) for x in e) <= 1e-15
            assert all(math.isfinite(x) for x in c.get(TAU))
            c.step(0.0, 1e-3)
            assert c.errors() == []


def test_declared_dependencies_units_and_bounds(fmus):
    from xml.etree import ElementTree

    from fmpy import read_model_description

    def deps(md, section):
        return {u.variable.name: sorted(d.name for d in u.dependencies) for u in getattr(md, section)}

    inputs = sorted(Q + QD + REFS)
    plant = read_model_description(str(fmus["ArmPlant"]))
    assert all(d == [] for d in deps(plant, "outputs").values())
    init = deps(plant, "initialUnknowns")
    assert init["q[2]"] == ["q0[2]"] and init["qd[1]"] == ["qd0[1]"]
    assert init["p[3]"] == sorted(["h0", "l2", "l3", *(f"q0[{i}]" for i in IDX)])
    ctrl = read_model_description(str(fmus["TaskSpaceController"]))
    out = deps(ctrl, "outputs")
    assert out["e[1]"] == sorted(Q + REFS[:3]) and out["tau[3]"] == inputs and out["u[2]"] == inputs
    assert deps(ctrl, "initialUnknowns")["e[2]"] == sorted(Q + REFS[:3] + ["nominal.h0", "nominal.l2", "nominal.l3"])
    joint = read_model_description(str(fmus["JointPidController"]))
    assert deps(joint, "outputs")["q_ref[1]"] == REFS[:3]
    units = {v.name: v.unit for v in joint.modelVariables}
    assert (units["kp[1]"], units["kd[2]"], units["ki[3]"]) == ("N.m/rad", "N.m.s/rad", "N.m/(rad.s)")
    assert (units["ct.kp[1]"], units["ct.kd[2]"], units["ct.ki[3]"]) == ("1/s2", "1/s", "1/s3")
    import zipfile
    with zipfile.ZipFile(fmus["TaskSpaceController"]) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    one = root.find("UnitDefinitions/Unit[@name='1']")
    assert one is not None and one.find("BaseUnit") is not None and one.find("BaseUnit").attrib == {}
    substeps = next(v for v in plant.modelVariables if v.name == "substeps")
    assert (substeps.min, substeps.max) == ("1", "1000")


def test_instantiations_do_not_grow_sys_path(fmus):
    """pythonfmu inserts the resource directory into sys.path at every fmi2Instantiate; the slave keeps one."""
    import sys

    lengths = []
    for i in range(6):
        with FmuUnit(fmus["TaskTrajectory"], f"t{i}") as u:
            u.initialize(0.0, 1.0)
            lengths.append(len(sys.path))
    assert len(set(lengths[1:])) == 1, lengths
    assert len(sys.path) == len(set(sys.path))


def test_a_slave_that_cannot_start_is_refused_with_a_message_of_a_category(fmus, tmp_path):
    """pythonfmu logs a failed instantiation with category NULL (OMSimulator aborts on it): the C front gives
    every message a category, and fmi2Instantiate returns NULL."""
    from ctypes import byref

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation

    md = read_model_description(str(fmus["TaskTrajectory"]))
    d = Path(extract(str(fmus["TaskTrajectory"]), unzipdir=str(tmp_path / "u")))
    module = (d / "resources" / "slavemodule.txt").read_text().strip()
    (d / "resources" / f"{module}.py").write_text("raise RuntimeError('this slave cannot start')\n")
    import sys

    sys.modules.pop(module, None)        # pythonfmu imports the script as a module: not the one of an earlier test
    messages = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append((status, category,
                                                                                                   message)))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="broken")
    component = fmu.fmi2Instantiate(b"broken", fmi2CoSimulation, md.guid.encode(),
                                    (d / "resources").as_uri().encode(), byref(callbacks), 0, 0)
    fmu.freeLibrary()
    assert component is None
    assert messages and all(category for _, category, _ in messages), messages
    assert any(status >= 3 and b"this slave cannot start" in message for status, _, message in messages), messages
