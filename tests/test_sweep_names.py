"""A sweep names its parameters as ``--set`` does, by the FMUs' variables (``trajectory.lift.accel``,
``controller.estimator``, ``plant.substeps``) and the run settings: the spec's check refuses a configuration's
field name, and the command a case prints to re-run it goes through the command line to the case's scenario."""
import re
import shlex

import pytest

import arm_app.direct
from arm_app.scenarios import InvalidParameterError, build_scenario
from arm_app.sweep_spec import SpecError, expand_cases, rerun_command, spec_from_dict
from cosim.__main__ import main as cli

EXP2 = {"scenario": "exp2-estimation", "backend": "direct", "set": {"t_end": 0.5, "plant.substeps": 2},
        "vary": {"trajectory.lift.accel": {"grid": [0.4, 0.55]}, "controller.estimator": {"grid": ["gradient", "iv"]},
                 "controller.K_I[3]": {"grid": [-200.0]}, "plant.m_load": {"grid": [10.0, 20.0]}}}
PLANAR = {"scenario": "planar2-lift", "backend": "batched", "set": {"t_end": 0.3},
          "vary": {"trajectory.lift.accel": {"grid": [0.3]}, "plant.substeps": {"grid": [1, 3]},
                   "controller.nominal.mass[2]": {"normal": [3.0, 0.1]}}, "samples": 2}


def built_by_the_cli(monkeypatch, tmp_path, argv) -> object:
    """The scenario ``python -m cosim ARGV`` runs (``run --master direct``), its simulation left out."""
    seen = []
    monkeypatch.setattr(arm_app.direct, "simulate_direct", lambda sc, **kw: seen.append(sc))
    assert cli([*argv, "--out", str(tmp_path)]) == 0
    assert len(seen) == 1
    return seen[0]


@pytest.mark.parametrize("d", [EXP2, PLANAR], ids=["exp2-estimation", "planar2-lift"])
def test_a_cases_rerun_command_runs_the_cases_scenario_through_the_cli(monkeypatch, tmp_path, capsys, d):
    spec = spec_from_dict(d)
    cases = expand_cases(spec)
    assert len(cases) == (8 if d is EXP2 else 4)
    for case in cases:
        words = shlex.split(rerun_command(spec, case))
        assert words[:4] == ["python", "-m", "cosim", "run"] and "--set" in words
        sc = built_by_the_cli(monkeypatch, tmp_path, words[3:])
        assert sc == build_scenario(spec.scenario, spec.payload, dict(case.overrides))
        values = dict(case.values)
        assert sc.trajectory.accel == values["trajectory.lift.accel"] and sc.t_end == spec.scenario_overrides["t_end"]
        if d is EXP2:
            assert sc.substeps == 2 and sc.controller.estimator_kind == values["controller.estimator"]
            assert sc.controller.K_I[2] == -200.0 and sc.plant.m_load == values["plant.m_load"]
        else:
            assert sc.substeps == values["plant.substeps"]
            assert sc.controller.nominal.links[1].mass == values["controller.nominal.mass[2]"]
    capsys.readouterr()


@pytest.mark.parametrize("scenario, name, value, fmu_name", [
    ("exp2", "trajectory.accel", 0.4, "trajectory.lift.accel"),
    ("exp1", "trajectory.speed", 0.2, "trajectory.square.speed"),
    ("exp2-estimation", "controller.estimator_kind", "iv", "controller.estimator"),
    ("planar2-lift", "trajectory.accel", 0.4, "trajectory.lift.accel"),
    ("planar2-lift", "controller.estimator_kind", "iv", "controller.estimator"),
])
def test_a_configurations_name_is_refused_naming_the_fmu_variable(capsys, tmp_path, scenario, name, value, fmu_name):
    message = f"unknown parameter '{name}': the FMU variable is {fmu_name}"
    for key in ("vary", "set"):
        d = {"scenario": scenario, key: {name: {"grid": [value]} if key == "vary" else value}}
        if key == "set":
            d["vary"] = {"h": {"grid": [1e-3]}}
        where = f"vary.'{name}'" if key == "vary" else "set"
        with pytest.raises(SpecError, match=f"^{re.escape(f'{where}: {message}')}$"):
            spec_from_dict(d)
    assert cli(["run", scenario, "--set", f"{name}={value}", "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err
    spec = spec_from_dict({"scenario": scenario, "set": {"t_end": 0.1}, "vary": {fmu_name: {"grid": [value]}}})
    assert expand_cases(spec)[0].values == ((fmu_name, value),)        # the result column: the FMU's name


def test_plant_substeps_and_the_run_setting_substeps_are_one_parameter():
    assert build_scenario("exp2", overrides={"plant.substeps": 3}) == build_scenario("exp2", overrides={"substeps": 3})
    with pytest.raises(SpecError, match=r"^vary\.'plant\.substeps': plant\.substeps is given twice \(substeps is "
                                        r"plant\.substeps\)$"):
        spec_from_dict({"scenario": "exp2", "set": {"substeps": 2}, "vary": {"plant.substeps": {"grid": [1, 3]}}})


def test_the_values_are_the_fmus_too():
    """A value that stands for another in the FMU does so in ``--set`` and in a sweep: ``K_I[i] = 0`` the rule,
    ``dv_max[i] = 0`` no velocity weight (inf); a joint controller's gain of the other law has no effect."""
    rule = build_scenario("exp2-integral", overrides={"controller.K_I[3]": 0.0})
    assert rule == build_scenario("exp2-integral", overrides={"controller.K_I[3]": None})
    assert rule.controller.K_I == (None, None, None) and build_scenario("exp2-integral").controller.K_I[2] == -350.0
    free = build_scenario("exp2", overrides={"controller.dv_max[2]": 0.0})
    assert free == build_scenario("exp2") and free.controller.dv_max[1] == float("inf")        # the default
    assert build_scenario("exp2", overrides={"controller.dv_max[2]": 0.5}).controller.dv_max[1] == 0.5
    ct = build_scenario("exp2", overrides={"controller": "computed-torque", "controller.ct.kp[2]": 30.0,
                                           "controller.kp[2]": 0.0})
    assert ct.controller.law == "computed-torque" and ct.controller.kp == (None, 30.0, None)
    with pytest.raises(InvalidParameterError, match=r"^controller\.kp\[2\] = 30\.0 has no effect with "
                                                    r"controller=computed-torque \(it uses controller\.ct\.kp\[2\]\)$"):
        build_scenario("exp2", overrides={"controller": "computed-torque", "controller.kp[2]": 30.0})
    with pytest.raises(InvalidParameterError, match=r"^controller\.law: the law follows the run setting controller="):
        build_scenario("exp2", overrides={"controller": "joint-pid", "controller.law": "computed-torque"})
