"""The parameter tables: FMI values and configurations round-trip, defaults agree, sentinels and nesting."""
import math

import pytest

from fmu_common.params import Param, ParameterTable
from fmu_controller.controller import ControllerConfig
from fmu_controller.joint_controller import JointControllerConfig
from fmu_controller.parameters import (CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, JOINT_GAINS, joint_gain_values,
                                       joint_gains_from)
from fmu_plant.arm import ArmModel, ArmParams, InvalidParameterError
from fmu_plant.parameters import ARM_TABLE, DEFAULT_TIP, PLANT_TABLE, PlantConfig
from fmu_trajectory.parameters import TRAJECTORY_TABLE, TrajectoryConfig
from fmu_trajectory.trajectory import SquareOnConveyor, VerticalLift

TABLES = {"arm": ARM_TABLE, "plant": PLANT_TABLE, "controller": CONTROLLER_TABLE,
          "joint controller": JOINT_CONTROLLER_TABLE, "trajectory": TRAJECTORY_TABLE}


@pytest.mark.parametrize("name", TABLES)
def test_defaults_round_trip(name):
    table = TABLES[name]
    assert table.config(table.values()) == table.config_type()


@pytest.mark.parametrize("name", TABLES)
def test_every_variable_has_a_value_and_a_description(name):
    table = TABLES[name]
    variables = table.variables()
    names = [v.name for v in variables]
    assert len(set(names)) == len(names)
    assert set(names) == set(table.values())
    for v in variables:
        assert v.description
        assert v.causality == "parameter"
        assert v.kind in (float, bool, int, str)
        if v.kind is float:
            assert v.unit, f"{name}: Real {v.name} has no unit"


def test_arm_table_names_and_start_values():
    values = ARM_TABLE.values()
    p = ArmParams()
    assert values["m2"] == p.m2 and values["lc3"] == p.lc3 == 0.4
    assert [values[f"I2[{i}]"] for i in (1, 2, 3)] == list(p.I2)
    assert values["load_model"] == 1             # the FMU's code of "mass" (1: mass, 2: weight)
    assert len(values) == 30          # with the rigid payload: load_com[3], load_inertia[3], load_inertia_xz


def test_changed_arm_round_trips():
    p = ArmParams(m2=27.0, lc3=0.35, I2=(0.01, 1.2, 1.2), friction=(1.0, 2.0, 3.0), m_load=7.5,
                  load_model="weight", tau_max=(400.0, 450.0, 300.0))
    assert ARM_TABLE.config(ARM_TABLE.values(p)) == p


def test_plant_default_start_is_the_tip_at_the_start_of_exp2():
    cfg = PlantConfig()
    tip = ArmModel(cfg.arm).tip_position(cfg.q0)
    assert max(abs(a - b) for a, b in zip(tip, DEFAULT_TIP)) < 1e-12
    assert cfg.q0[2] < 0.0   # elbow up
    values = PLANT_TABLE.values()
    assert values["q0[3]"] == cfg.q0[2] and values["substeps"] == 1
    assert "nominal.m2" not in values and "m2" in values


def test_plant_substeps_bounds():
    with pytest.raises(InvalidParameterError, match=r"substeps must be an integer in \[1, 1000\], got 1001"):
        PlantConfig(substeps=1001)
    with pytest.raises(InvalidParameterError, match="got 0"):
        PLANT_TABLE.config({**PLANT_TABLE.values(), "substeps": 0})
    sub = next(v for v in PLANT_TABLE.variables() if v.name == "substeps")
    assert (sub.kind, sub.min, sub.max) == (int, 1, 1000)


def test_controller_sentinel_and_nominal_model():
    cfg = ControllerConfig(integral=(True, False, True), K_I=(None, None, -350.0), dv_max=(math.inf, 0.5, math.inf),
                           tau_max=(400.0, 450.0, 300.0), nominal=ArmParams(m2=27.0, tau_max=(400.0, 450.0, 300.0)))
    values = CONTROLLER_TABLE.values(cfg)
    assert [values[f"K_I[{i}]"] for i in (1, 2, 3)] == [0.0, 0.0, -350.0]   # None -> the sentinel 0
    assert values["nominal.m2"] == 27.0
    assert not any(k.startswith("nominal.tau_max") for k in values)          # shared with tau_max
    back = CONTROLLER_TABLE.config(values)
    assert back == cfg
    assert back.K_I == (None, None, -350.0)
    assert back.nominal.tau_max == (400.0, 450.0, 300.0)


def test_controller_defaults_and_declarations():
    values = CONTROLLER_TABLE.values()
    # no velocity weight: the FMU's 0 (no infinite start value), the configuration's inf
    assert values["dv_max[2]"] == 0.0 and values["K_I[1]"] == 0.0 and values["feedforward"] is True
    assert CONTROLLER_TABLE.config(values).dv_max == (math.inf,) * 3
    by_name = {v.name: v for v in CONTROLLER_TABLE.variables()}
    assert not any(v.allow_inf for v in by_name.values())
    assert by_name["K_I[3]"].max == 0.0 and by_name["K_I[3]"].unit == "1/s3"
    assert by_name["nominal.m_load"].description == "nominal model: payload at the tip of link 3"
    assert by_name["integral[2]"].description == "integral action on axis (2)"


def test_controller_values_are_validated_by_the_configuration():
    values = {**CONTROLLER_TABLE.values(), "integral[3]": True, "K_I[3]": 350.0}
    with pytest.raises(InvalidParameterError, match=r"K_I\[3\] = 350.0 is not stable"):
        CONTROLLER_TABLE.config(values)


@pytest.mark.parametrize("law", ["pid", "computed-torque"])
def test_joint_controller_round_trip_with_each_law_s_gains(law):
    cfg = JointControllerConfig(law=law, kp=(None, 120.0, None), omega=12.0, nominal=ArmParams(m3=22.0))
    values = {**JOINT_CONTROLLER_TABLE.values(cfg), **joint_gain_values(cfg)}
    prefix, other = ("", "ct.") if law == "pid" else ("ct.", "")
    assert values[f"{prefix}kp[2]"] == 120.0 and values[f"{prefix}kp[1]"] == 0.0 and values[f"{other}kp[2]"] == 0.0
    back = JOINT_CONTROLLER_TABLE.config(values, **joint_gains_from(values))
    assert back == cfg and back.kp == (None, 120.0, None)


def test_joint_gains_have_the_units_of_their_law():
    by_name = {v.name: v for v in JOINT_GAINS}
    assert [by_name[n].unit for n in ("kp[1]", "kd[1]", "ki[1]")] == ["N.m/rad", "N.m.s/rad", "N.m/(rad.s)"]
    assert [by_name[n].unit for n in ("ct.kp[1]", "ct.kd[1]", "ct.ki[1]")] == ["1/s2", "1/s", "1/s3"]
    assert len(by_name) == 18


def test_a_gain_of_the_other_law_is_refused():
    values = {**JOINT_CONTROLLER_TABLE.values(), **joint_gain_values(JointControllerConfig()), "ct.kd[3]": 5.0}
    message = r"ct\.kd\[3\] = 5\.0 has no effect with law = 'pid' \(it uses kd\)"
    with pytest.raises(InvalidParameterError, match=message):
        joint_gains_from(values)


def test_trajectory_table():
    cfg = TrajectoryConfig(scenario="exp1", square=SquareOnConveyor(side=0.2), lift=VerticalLift(accel=8.0))
    values = TRAJECTORY_TABLE.values(cfg)
    assert values["scenario"] == 1 and values["square.side"] == 0.2 and values["lift.accel"] == 8.0
    assert TRAJECTORY_TABLE.config(values) == cfg
    assert cfg.reference is cfg.square
    by_name = {v.name: v for v in TRAJECTORY_TABLE.variables()}
    assert by_name["lift.t_acc"].description == "exp2: duration of the acceleration and of the deceleration"
    with pytest.raises(InvalidParameterError, match="scenario must be one of"):
        TrajectoryConfig(scenario="exp3")


def test_a_table_names_an_unknown_field():
    with pytest.raises(ValueError, match="ArmParams has no field 'mass2'"):
        ParameterTable(ArmParams, [Param("mass2", "kg", "x")])
