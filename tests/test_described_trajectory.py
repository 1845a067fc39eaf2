"""The trajectory of an arm described as data (fmu_plant/arms/planar2.toml): the paper's references in base x, y, z,
output along the arm's task axes (x, z) through the trajectory's slave class and FMU build, equal to the Python
trajectory's components to the bit."""
import shutil

import pytest

from fmu_plant.chain import load_description
from fmu_trajectory.parameters import TRAJECTORY_TABLE
from fmu_trajectory.trajectory_fmi import TRAJECTORY_VARIABLES, task_trajectory

H = 1e-3
STEPS = 4000


def test_the_slave_class_is_sized_by_the_task_axes():
    cls = task_trajectory(load_description("planar2").task)
    names = [v.name for v in cls.VARIABLES if v.causality == "output"]
    assert names == ["p_ref[1]", "p_ref[2]", "v_ref[1]", "v_ref[2]", "a_ref[1]", "a_ref[2]"]
    assert [v.description for v in cls.VARIABLES if v.name.startswith("a_ref")] == [
        "reference tip acceleration (x)", "reference tip acceleration (z)"]
    assert [v.name for v in cls.VARIABLES if v.causality == "parameter"] == [
        v.name for v in TRAJECTORY_VARIABLES if v.causality == "parameter"]
    assert task_trajectory(("x", "z")) is cls
    for bad in ((), ("x", "x"), ("x", "w")):
        with pytest.raises(ValueError, match=r"^task axes must be distinct names of \('x', 'y', 'z'\), got"):
            task_trajectory(bad)


@pytest.fixture(scope="module")
def trajectory_fmu():
    from arm_app.build import ensure_built

    return ensure_built(names=["Planar2Trajectory"])["Planar2Trajectory"]


def run_fmu(path, tmp_path, start):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "unzip")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="planar2")
    outs = [vr[f"{b}[{i}]"] for b in ("p_ref", "v_ref", "a_ref") for i in (1, 2)]
    rows = []
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        for name, value in start.items():
            (fmu.setInteger if isinstance(value, int) else fmu.setReal)([vr[name]], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(STEPS):
            rows.append(tuple(fmu.getReal(outs)))
            fmu.doStep(k * H, H)
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(tmp_path / "unzip", ignore_errors=True)
    return rows


@pytest.mark.parametrize("start", [
    {"scenario": 2, "lift.x0": 0.55, "lift.z0": 0.2, "lift.t_start": 0.5, "lift.accel": 0.8, "lift.a_lead": 0.002},
    {"scenario": 1, "square.x0": 0.6, "square.z0": 0.3, "square.side": 0.2, "square.speed": 0.4},
], ids=["lift", "square"])
def test_the_planar_trajectory_fmu_is_the_trajectorys_x_and_z_to_the_bit(trajectory_fmu, tmp_path, start):
    got = run_fmu(trajectory_fmu, tmp_path, start)
    from arm_app.scenarios import lift_start

    ref = TRAJECTORY_TABLE.config({**TRAJECTORY_TABLE.values(), **lift_start("planar2"), **start}).reference
    want = []
    for k in range(STEPS):
        p, v, a = ref.evaluate(k * H)
        want.append((p[0], p[2], v[0], v[2], a[0], a[2]))
    worst = max(abs(x - y) for r, s in zip(got, want) for x, y in zip(r, s))
    print(f"{start['scenario']}: largest difference FMU - Python over {STEPS} steps: {worst}")
    assert worst == 0.0 and got == want
    assert len({r[1] for r in got}) > 100                        # z moves in both references


def test_the_planar_trajectory_fmu_validates_and_bundles_no_arm(trajectory_fmu):
    import zipfile

    from fmpy.validation import validate_fmu

    assert validate_fmu(str(trajectory_fmu)) == []
    assert not any(n.startswith("resources/fmu_plant/") for n in zipfile.ZipFile(trajectory_fmu).namelist())


def test_the_planar_trajectory_fmu_starts_as_the_arms_lift(trajectory_fmu, tmp_path):
    """Its start values are planar2-lift's lift from the tip of the description's start pose: with none set, the
    FMU outputs the scenario's reference (the plant and the controller FMUs start at that pose too)."""
    from arm_app.scenarios import build_scenario

    got = run_fmu(trajectory_fmu, tmp_path, {})
    reference = build_scenario("planar2-lift").reference()
    want = [tuple(x for c in reference(k * H) for x in c) for k in range(STEPS)]
    assert got == want
    assert got[0][:2] == pytest.approx((0.575017, 0.393390), abs=1e-6)       # the tip at q0 = (-0.2, 1.6)
    assert got[-1][1] - got[0][1] == pytest.approx(0.18, abs=1e-9)           # 0.18 m up


def test_start_values_of_the_trajectory_class_are_checked():
    from fmu_common.errors import InvalidParameterError

    cls = task_trajectory(("x", "z"), (("lift.x0", 0.4),))
    start = cls.DECLARATION.start
    assert start["lift.x0"] == 0.4 and start["lift.z0"] == TRAJECTORY_TABLE.values()["lift.z0"]
    with pytest.raises(ValueError, match=r"start values of unknown trajectory parameters \['lift.w0'\]"):
        task_trajectory(("x", "z"), (("lift.w0", 0.4),))
    with pytest.raises(InvalidParameterError, match="t_acc must be > 0"):
        task_trajectory(("x", "z"), (("lift.t_acc", 0.0),))
