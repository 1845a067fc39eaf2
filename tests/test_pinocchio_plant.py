"""PinocchioArmPlant.fmu: an independent plant (Pinocchio's pin.aba on a generated URDF) with
ArmPlant's interface. Swapping it in by configuration gives the same closed loop to 1e-9 m."""
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from conftest import in_ci, require
from cosim.__main__ import main
from cosim.results import read_csv
from arm_app.mapping import fmu_parameters
from arm_app.scenarios import build_scenario
from cosim.ssp import write_ssp
from arm_app.systems import scenario_system, simulate_fmus, simulate_ssp
from arm_app.wiring import loop_connections
from fmu_plant.arm import ArmModel, ArmParams


@pytest.fixture(scope="module")
def pin_fmu(fmus):
    if "PinocchioArmPlant" not in fmus:
        if in_ci():
            pytest.fail("pin is a test dependency: PinocchioArmPlant.fmu must be built in CI")
        pytest.skip("pin is not installed")
    return fmus["PinocchioArmPlant"]


def test_urdf_model_matches_the_hand_derived_dynamics():
    require("pinocchio")
    from fmu_plant.pinocchio_arm import PinocchioArm, arm_urdf

    rng = np.random.default_rng(5)
    for load_model in ("mass", "weight"):
        p = ArmParams(m_load=12.0, load_model=load_model, friction=(1.0, 2.0, 3.0), I2=(0.1, 1.4, 1.35), lc3=0.33)
        assert "<mass value=\"12.0\"/>" in arm_urdf(p) or load_model == "weight"
        ours, theirs = ArmModel(p), PinocchioArm(p)
        for _ in range(100):
            q, v, t = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3), rng.uniform(-100, 100, 3)
            np.testing.assert_allclose(theirs.joint_acceleration(*q, *v, *t), ours.joint_acceleration(*q, *v, *t),
                                       rtol=0, atol=1e-9)
            pos, vel = theirs.tip(q, v)
            np.testing.assert_allclose(pos, ours.tip_position(q), atol=1e-12)
            np.testing.assert_allclose(vel, ours.tip_velocity(q, v), atol=1e-12)


def test_pinocchio_plant_passes_validation(pin_fmu):
    assert validate_fmu(str(pin_fmu)) == []


@pytest.mark.parametrize("name, payload", [("exp1", "mass"), ("exp2", "mass"), ("exp2", "weight"),
                                           ("exp2-integral", "mass")])
def test_closed_loop_with_pinocchio_plant_equals_arm_plant(fmus, pin_fmu, name, payload):
    sc = build_scenario(name, payload)
    ours = simulate_fmus(sc)
    theirs = simulate_fmus(sc, system=scenario_system(sc, fmus, swap={"plant": pin_fmu}))
    for i in (1, 2, 3):
        assert np.abs(ours[f"plant.p[{i}]"] - theirs[f"plant.p[{i}]"]).max() <= 1e-9


def test_swap_by_command_line_and_by_ssp_file(fmus, pin_fmu, tmp_path):
    assert main(["run", "exp2", "--master", "fmpy", "--set", "t_end=0.5", "--set", f"plant.fmu={pin_fmu}",
                 "--out", str(tmp_path / "cli")]) == 0
    cli = read_csv(tmp_path / "cli" / "exp2.csv")
    sc = build_scenario("exp2", "mass", {"t_end": 0.5})
    ref = simulate_fmus(sc)
    path = write_ssp(tmp_path / "pin.ssp", "exp2-pinocchio",
                     {"plant": pin_fmu, "controller": fmus["TaskSpaceController"],
                      "trajectory": fmus["TaskTrajectory"]},
                     fmu_parameters(sc), 0.0, sc.t_end, loop_connections())
    via_ssp = simulate_ssp(path, sc)
    for r in (cli, via_ssp):
        assert max(np.abs(r[f"plant.p[{i}]"] - ref[f"plant.p[{i}]"]).max() for i in (1, 2, 3)) <= 1e-9
