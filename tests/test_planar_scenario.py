"""The planar two-link arm (``fmu_plant/arms/planar2.toml``) through the application's scenario route: the scenario
``planar2-lift`` built by its FMU variable names, its direct simulation, its FMUs in the master (Gauss-Seidel and
Jacobi), its SSP file and the command line; every FMU run equal to the direct one to 0.0 on every column."""
from dataclasses import replace

import numpy as np
import pytest

from arm_app.direct import simulate_continuous, simulate_direct
from arm_app.mapping import fmu_parameters
from arm_app.scenarios import ARM_SCENARIOS, SCENARIOS, build_scenario
from arm_app.systems import export_ssp, scenario_system, simulate_fmus, simulate_ssp
from arm_app.wiring import deviation
from cosim.__main__ import main
from cosim.results import read_result
from fmu_plant.arm import InvalidParameterError
from fmu_plant.chain import ChainDescription, ChainModel, load_description

NAME = "planar2-lift"
ARM = load_description("planar2")
COLUMNS = ("time", "plant.q[1]", "plant.q[2]", "plant.qd[1]", "plant.qd[2]", "plant.p[1]", "plant.p[2]",
           "trajectory.p_ref[1]", "trajectory.p_ref[2]", "trajectory.v_ref[1]", "trajectory.v_ref[2]",
           "trajectory.a_ref[1]", "trajectory.a_ref[2]", "controller.tau[1]", "controller.tau[2]")
# the gripper open at the start, closed on the payload at 0.5 s, opened at 1.5 s (timed events on plant.grip)
GRIP = ((0.0, "plant", "grip", 0.0), (0.5, "plant", "grip", 1.0), (1.5, "plant", "grip", 0.0))


@pytest.fixture(scope="module")
def sc():
    return build_scenario(NAME)


@pytest.fixture(scope="module")
def direct(sc):
    return simulate_direct(sc)


def worst(a, b) -> float:
    """The largest difference of the results ``a`` and ``b`` over every column (the same columns asserted)."""
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    return max(float(np.max(np.abs(a[c] - b[c]))) for c in b.dtype.names)


def equal_bits(a, b) -> bool:
    return a.dtype.names == b.dtype.names and all(a[c].tobytes() == b[c].tobytes() for c in b.dtype.names)


def test_every_described_arm_has_its_lift_scenario():
    assert ARM_SCENARIOS == {"planar2-lift": "planar2"}
    assert NAME in SCENARIOS


def test_the_scenario_is_the_arm_described(sc):
    assert isinstance(sc.plant, ChainDescription) and sc.plant == ARM and sc.arm == "planar2"
    assert sc.plant.m_load == 1.0 and sc.plant.load_model == "mass"      # the description's payload
    assert sc.controller.nominal == ARM and sc.controller.integral == (True, True)
    assert sc.q0 == load_description("planar2").start == (-0.2, 1.6) and sc.qd0 == (0.0, 0.0) and sc.task == ("x", "z")
    # the lift starts at the tip of the start pose, and the references are its x and z
    tip = ChainModel(ARM).tip_position(sc.q0)
    assert (sc.trajectory.x0, sc.trajectory.z0) == (float(tip[0]), float(tip[1]))
    p_ref, v_ref, a_ref = sc.reference()(0.5)
    assert p_ref == (sc.trajectory.x0, sc.trajectory.z0 + 0.5 * 0.5 * 0.3 ** 2) and v_ref == (0.0, 0.15)
    assert a_ref == (0.0, 0.5)
    assert (sc.t_end, sc.h, sc.substeps, sc.n_steps) == (2.0, 1e-3, 1, 2000)


def test_the_direct_run_records_the_arms_columns_and_tracks_the_lift(direct):
    assert direct.dtype.names == COLUMNS and len(direct) == 2001
    rise = direct["plant.p[2]"][-1] - direct["plant.p[2]"][0]
    e = np.abs(deviation(direct))
    print(f"planar2-lift: tip rise {rise:.6f} m, largest |p - p_ref| {e.max():.3e} m, at the end {e[-1].max():.3e} m")
    assert 0.1799 < rise < 0.1801                   # the lift of 0.18 m
    assert e.max() < 5e-5 and e[-1].max() < 5e-6
    assert direct["plant.p[1]"][0] == direct["trajectory.p_ref[1]"][0]     # it starts on its reference


def test_integral_action_takes_up_a_payload_the_model_does_not_know():
    r = simulate_direct(build_scenario(NAME, overrides={"controller.nominal.m_load": 0.0}))
    e = np.abs(deviation(r))
    print(f"controller.nominal.m_load = 0: largest |p - p_ref| {e.max():.4f} m, at the end {e[-1].max():.2e} m")
    assert 0.02 < e.max() < 0.03 and e[-1].max() < 2e-3


def test_the_continuous_loop_is_the_limit_of_the_sampled_one(sc, direct):
    c = simulate_continuous(sc)
    assert c.dtype.names == COLUMNS
    assert all(np.array_equal(c[f"trajectory.{v}[{i}]"], direct[f"trajectory.{v}[{i}]"])
               for v in ("p_ref", "v_ref", "a_ref") for i in (1, 2))
    tip = max(float(np.max(np.abs(c[f"plant.p[{i}]"] - direct[f"plant.p[{i}]"]))) for i in (1, 2))
    print(f"continuous - sampled (h = 1 ms) tip: {tip:.2e} m")
    assert 1e-6 < tip < 5e-5


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_fmus_equal_the_direct_run_to_0(sc, direct, algorithm):
    system = scenario_system(sc)
    assert [u.fmu.stem for u in system.units] == ["Planar2Plant", "Planar2Controller", "Planar2Trajectory"]
    assert len(system.connections) == 12          # q, qd (2 each), p_ref, v_ref, a_ref (2 each), tau (2)
    got = simulate_fmus(sc, algorithm, system)
    want = direct if algorithm == "gauss-seidel" else simulate_direct(sc, delay=True)
    print(f"{algorithm}: largest difference FMUs - direct over {len(want)} rows, {len(COLUMNS)} columns: "
          f"{worst(got, want)}")
    assert worst(got, want) == 0.0 and equal_bits(got, want)


@pytest.mark.parametrize("payload, overrides", [
    ("weight", {}), ("mass", {"substeps": 2, "t_end": 1.0}),
    ("mass", {"plant.q_noise": 1e-4, "plant.qd_noise": 1e-3, "plant.noise_seed": 3, "t_end": 1.0})],
    ids=["weight", "substeps", "noise"])
def test_the_fmus_equal_the_direct_run_with_the_plants_options(payload, overrides):
    sc = build_scenario(NAME, payload, overrides)
    want = simulate_direct(sc)
    assert worst(want, simulate_direct(build_scenario(NAME, overrides={"t_end": sc.t_end}))) > 0.0
    assert equal_bits(simulate_fmus(sc), want)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("events", [GRIP, ((1.0, "plant", "m_load", 3.0),)], ids=["grip", "m_load"])
def test_timed_events_on_the_plant_run_alike(sc, direct, algorithm, events):
    s = replace(sc, events=events)
    want = simulate_direct(s, delay=algorithm == "jacobi")
    assert worst(want, direct) > 1.0                # the events change the run (the torque, N m)
    got = simulate_fmus(s, algorithm)
    assert worst(got, want) == 0.0 and equal_bits(got, want)


def test_the_ssp_file_runs_as_the_direct_simulation(sc, direct, tmp_path):
    import zipfile

    path = export_ssp(sc, tmp_path / "planar2.ssp")
    names = zipfile.ZipFile(path).namelist()
    assert {f"resources/{s}.fmu" for s in ("Planar2Plant", "Planar2Controller", "Planar2Trajectory")} <= set(names)
    got = simulate_ssp(path, sc)
    print(f"SSP file -> simulate_ssp - direct: {worst(got, direct)}")
    assert worst(got, direct) == 0.0 and equal_bits(got, direct)
    jacobi = simulate_ssp(path, sc, "jacobi")
    assert equal_bits(jacobi, simulate_direct(sc, delay=True))


def test_set_takes_the_fmus_names_and_changes_the_run(direct):
    sc = build_scenario(NAME, overrides={"plant.m_load": 2.0, "controller.dx_max[1]": 0.005,
                                         "trajectory.lift.accel": 0.6, "substeps": 2})
    pars = fmu_parameters(sc)
    assert pars["plant"]["m_load"] == 2.0 and pars["plant"]["substeps"] == 2
    assert pars["controller"]["dx_max[1]"] == 0.005 and pars["controller"]["dx_max[2]"] == 0.01
    assert pars["trajectory"]["lift.accel"] == 0.6 and sc.trajectory.accel == 0.6
    r = simulate_direct(replace(sc, t_end=0.5))
    assert np.abs(r["controller.tau[1]"] - direct["controller.tau[1]"][:501]).max() > 1.0
    # another start pose: the lift starts at its tip, unless the lift's start is set too
    moved = build_scenario(NAME, overrides={"plant.q0[2]": 1.5})
    tip = ChainModel(ARM).tip_position((-0.2, 1.5))
    assert moved.q0 == (-0.2, 1.5) and (moved.trajectory.x0, moved.trajectory.z0) == (float(tip[0]), float(tip[1]))
    held = build_scenario(NAME, overrides={"plant.q0[2]": 1.5, "trajectory.lift.z0": 0.4})
    assert (held.trajectory.x0, held.trajectory.z0) == (float(tip[0]), 0.4)
    # the link masses are the plant's, the nominal's the controller's; the payload model by its label
    sc = build_scenario(NAME, "weight", {"plant.mass[2]": 3.5, "controller.nominal.mass[2]": 3.2})
    assert sc.plant.links[1].mass == 3.5 and sc.controller.nominal.links[1].mass == 3.2
    assert sc.plant.load_model == "weight" and fmu_parameters(sc)["plant"]["load_model"] == 2


@pytest.mark.parametrize("key, value, match", [
    ("plant.bogus", 1.0, r"unknown parameter 'plant\.bogus'; the planar2 arm's plant has: length\[1\]"),
    ("plant.q0[3]", 1.0, r"index \[3\] of plant\.q0 is out of range 1\.\.2"),
    ("plant.q0", 1.0, r"plant\.q0 is a vector: set plant\.q0\[1\.\.2\]"),
    ("controller.nominal.I2[1]", 1.0, r"unknown parameter 'controller\.nominal\.I2\[1\]'"),
    ("gripper.x", 1.0, r"unknown parameter 'gripper\.x': no unit 'gripper'"),
    ("trajectory.square.speed", 1.0, r"^trajectory\.square\.speed: scenario planar2-lift follows "
                                     r"trajectory\.lift\.\*, not trajectory\.square\.\*$"),
    ("trajectory.accel", 0.5, r"^unknown parameter 'trajectory\.accel': the FMU variable is trajectory\.lift\.accel$"),
    ("controller.estimator_kind", "iv", r"^unknown parameter 'controller\.estimator_kind': the FMU variable is "
                                        r"controller\.estimator$"),
    ("trajectory.scenario", 1.0, r"follows trajectory\.lift\.\*, choose another scenario"),
    ("elbow", "down", r"elbow: the planar2 arm starts at plant\.q0"),
    ("controller", "joint-pid", r"controller=joint-pid: the planar2 arm has the task-space controller only"),
    ("t_stop", 1.0, r"unknown run setting 't_stop'"),
    ("plant.mass[1]", -1.0, r"plant: mass\[1\] must be > 0, got -1\.0"),
    ("plant.load_model", "heavy", r"plant\.load_model: load_model must be one of \('mass', 'weight'\)"),
    ("controller.dx_max[2]", 0.0, r"controller: dx_max\[2\] must be > 0"),
    ("t_end", 0.0105, r"t_end = 0\.0105 is not a whole number of steps"),
])
def test_a_bad_name_or_value_is_named(key, value, match):
    with pytest.raises(InvalidParameterError, match=match):
        build_scenario(NAME, overrides={key: value})


def run_cli(capsys, argv):
    rc = main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return rc, captured


def test_the_command_line_runs_exports_and_names_mistakes(capsys, tmp_path):
    quick = ["--set", "t_end=0.3"]
    assert run_cli(capsys, ["run", NAME, *quick, "--out", str(tmp_path / "fmus")])[0] == 0
    assert run_cli(capsys, ["run", NAME, *quick, "--master", "direct", "--out", str(tmp_path / "direct")])[0] == 0
    assert run_cli(capsys, ["export-ssp", NAME, str(tmp_path / "p.ssp"), *quick])[0] == 0
    assert run_cli(capsys, ["run", "--ssp", str(tmp_path / "p.ssp"), "--out", str(tmp_path / "ssp")])[0] == 0
    fmus = read_result(tmp_path / "fmus" / f"{NAME}.csv")
    assert fmus.dtype.names == COLUMNS and len(fmus) == 301
    want = simulate_direct(build_scenario(NAME, overrides={"t_end": 0.3}))
    for got in (fmus, read_result(tmp_path / "direct" / f"{NAME}.csv"), read_result(tmp_path / "ssp" / "p.csv")):
        assert worst(got, want) == 0.0            # the CSV holds every digit
    rc, captured = run_cli(capsys, ["run", NAME, "--set", "plant.bogus=1", "--out", str(tmp_path / "x")])
    assert rc == 2 and "unknown parameter 'plant.bogus'" in captured.err
    rc, captured = run_cli(capsys, ["export-ssp", NAME, str(tmp_path / "x.ssp"), "--set", "controller.dx_max=1"])
    assert rc == 2 and "controller.dx_max is a vector" in captured.err
    rc, captured = run_cli(capsys, ["poles", NAME, "--set", "elbow=down"])
    assert rc == 2 and "elbow: the planar2 arm starts at plant.q0" in captured.err
    rc, captured = run_cli(capsys, ["poles", NAME])
    assert rc == 0 and "-6.15904 +6.29264j 1/s   zeta = 0.69948" in captured.out
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.ssp").exists()


def test_the_linearised_poles_are_the_lqr_design():
    from fmu_controller.controller import closed_loop_poles
    from study.analysis import linearised_poles

    sc = build_scenario(NAME)
    rep = linearised_poles(sc)
    design = [p for g in sc.make_controller().gains for p in closed_loop_poles(g.g_pos, g.g_vel, g.K_I, 1.0)]
    assert len(rep.poles) == len(design) == 6         # q, qd of 2 joints, the integrals of x and z
    left, gap = list(rep.poles), 0.0
    for p in design:                                  # each designed pole matched by one pole of the loop
        k = int(np.argmin([abs(p - q) for q in left]))
        gap = max(gap, abs(p - left.pop(k)))
    print(f"planar2-lift at its end pose q = {rep.q_eq.round(6).tolist()}: largest |pole - design| {gap:.2e} 1/s")
    assert gap < 1e-6 and abs(rep.gamma[-1, -1] - 1.0) < 1e-12     # the model is the plant: Gamma = I
    assert sc.elbow == "down" and rep.q_eq[1] > 0                   # on the branch it starts on
    unknown = linearised_poles(build_scenario(NAME, overrides={"controller.nominal.m_load": 0.0}))
    assert 0.8 < unknown.gamma[-1, -1] < 0.83 and max(p.real for p in unknown.poles) < -1.5


def test_the_ssp_file_carries_events_on_the_gripper_and_the_payload(sc, tmp_path):
    from cosim.master import Event

    short = replace(sc, t_end=1.0)
    events = [Event(0.0, "plant", "grip", 0.0), Event(0.5, "plant", "grip", 1.0), Event(0.7, "plant", "m_load", 2.0)]
    path = export_ssp(short, tmp_path / "events.ssp", events=events)     # grip: a signal source; m_load: annotation
    got = simulate_ssp(path, short)
    want = simulate_direct(replace(short, events=tuple((e.time, e.unit, e.variable, e.value) for e in events)))
    assert worst(want, simulate_direct(short)) > 1.0
    assert equal_bits(got, want)
