"""The FMPy-like commands (info, simulate, validate, plot), run's new options, and timed events."""
import math
import re

import numpy as np
import pytest

import third_party_units
from cosim.__main__ import build_parser, main
from cosim.master import ConfigurationError, CoSimulation, Event, Unit
from cosim.results import read_result
from arm_app.scenarios import build_scenario
from cosim.ssp import read_events, read_experiment
from arm_app.systems import export_ssp, scenario_system


@pytest.fixture(scope="module")
def third_party(tmp_path_factory):
    out = tmp_path_factory.mktemp("third_party_cli")
    return {name: third_party_units.build(name, out) for name in ("LowPass", "Feedthrough")}


def cli(capsys, argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_info_lists_variables_with_causality_unit_and_start(fmus, capsys):
    rc, out, _ = cli(capsys, ["info", fmus["ArmPlant"]])
    assert rc == 0
    assert re.search(r"^  tau\[1\] +input +continuous +Real +N\.m +0\.0 ", out, flags=re.M), out
    assert re.search(r"^  m_load +parameter +tunable +Real +kg +0\.0 ", out, flags=re.M), out
    assert re.search(r"^  load_model +parameter +fixed +Integer +1 .*: 1 \(mass\), 2 \(weight\)$", out, flags=re.M), out


def test_simulate_any_fmu_with_start_values_and_an_input_file(third_party, tmp_path, capsys):
    (tmp_path / "in.csv").write_text("time,u[1],u[2]\n0,0,2\n1,1,2\n")
    out = tmp_path / "lp.csv"
    rc, text, err = cli(capsys, ["simulate", third_party["LowPass"], "--start", "T=0.1", "--input", tmp_path / "in.csv",
                                 "--stop-time", "1", "--step", "0.1", "--output", out])
    assert rc == 0, err
    r = read_result(out)
    assert len(r) == 11 and r.dtype.names == ("time", "y[1]", "y[2]", "y[3]")
    x, a = 0.0, 1.0 - math.exp(-1.0)          # the filter's exact step, input u[1](t) = t set at each t_k
    for k in range(10):
        x = x + a * (0.1 * k - x) if k else 0.0
    assert abs(r["y[1]"][-1] - x) < 1e-12, (r["y[1]"][-1], x)
    assert np.all(r["y[2]"][1:] == 2.0)


@pytest.mark.parametrize("argv, pattern", [
    (["--start", "X=1"], r"--start X: no variable 'X' in .*LowPass\.fmu"),
    (["--start", "y[1]=1"], r"--start y\[1\]: a continuous output cannot be set"),
    (["--start", "T=fast"], r"--start T: 'fast' is not a Real"),
    (["--start", "T"], r"--set expects NAME=VALUE|--start expects NAME=VALUE"),
    (["--stop-time", "-1"], r"--stop-time -1\.0: must be finite and after the start time"),
    (["--step", "0"], r"--step 0\.0: must be > 0"),
])
def test_simulate_mistakes_end_in_exit_2(third_party, capsys, argv, pattern):
    rc, _, err = cli(capsys, ["simulate", third_party["LowPass"], *argv])
    assert rc == 2 and re.search(pattern, err), err


def test_simulate_refuses_a_bad_input_file(third_party, tmp_path, capsys):
    for text, pattern in (("time,v\n0,1\n", r"column 'v' is not an input"), ("t,u[1]\n0,1\n", r"needs a header"),
                          ("time,u[1]\n1,0\n0,1\n", r"time not decreasing"), (b"\xff\xfe", r"cannot read it")):
        f = tmp_path / "bad.csv"
        f.write_bytes(text if isinstance(text, bytes) else text.encode())
        rc, _, err = cli(capsys, ["simulate", third_party["LowPass"], "--input", f])
        assert rc == 2 and re.search(pattern, err), err


def test_validate_given_files_and_a_missing_one(third_party, tmp_path, capsys):
    rc, out, _ = cli(capsys, ["validate", third_party["Feedthrough"]])     # pythonfmu 0.7 lists no InitialUnknowns
    assert rc == 1 and re.search(r"Feedthrough\.fmu: 1 problem\(s\)\n  ModelStructure/InitialUnknowns", out), out
    rc, _, err = cli(capsys, ["validate", tmp_path / "none.fmu"])
    assert rc == 2 and re.search(r"FMU .*none\.fmu does not exist", err), err


def test_plot_writes_a_png_and_names_an_unknown_column(fmus, tmp_path, capsys):
    assert cli(capsys, ["run", "exp2", "--stop-time", "0.1", "--out", tmp_path])[0] == 0
    rc, out, _ = cli(capsys, ["plot", tmp_path / "exp2.csv", "plant.p[3]", "trajectory.p_ref[3]"])
    assert rc == 0 and (tmp_path / "exp2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, err = cli(capsys, ["plot", tmp_path / "exp2.csv", "plant.z"])
    assert rc == 2 and re.search(r"no column 'plant\.z'; columns: plant\.q\[1\]", err), err
    rc, _, err = cli(capsys, ["plot", tmp_path / "none.csv"])
    assert rc == 2 and "no such file" in err


def test_run_stop_time_step_and_columns(fmus, tmp_path, capsys):
    rc, out, err = cli(capsys, ["run", "exp1", "--stop-time", "0.2", "--step", "0.002", "--columns",
                                "plant.p[1],plant.p[3]", "--out", tmp_path])
    assert rc == 0, err
    assert "100 steps of 0.002 s (fmpy, gauss-seidel)" in out      # the FMUs by default
    r = read_result(tmp_path / "exp1.csv")
    assert r.dtype.names == ("time", "plant.p[1]", "plant.p[3]") and len(r) == 101
    rc, _, err = cli(capsys, ["run", "exp1", "--stop-time", "0.2", "--columns", "plant.z", "--out", tmp_path])
    assert rc == 2 and "--columns: no column 'plant.z' in this run" in err
    rc, _, err = cli(capsys, ["run", "exp1", "--stop-time", "0.2", "--set", "t_end=1", "--out", tmp_path])
    assert rc == 2 and "--stop-time and --set t_end=... both given" in err


def test_set_names_are_the_fmus_names(fmus, tmp_path, capsys):
    base = ["run", "exp1", "--stop-time", "1.5"]
    assert cli(capsys, base + ["--out", tmp_path / "a"])[0] == 0
    assert cli(capsys, base + ["--set", "trajectory.square.speed=0.5", "--out", tmp_path / "b"])[0] == 0
    a, b = read_result(tmp_path / "a" / "exp1.csv"), read_result(tmp_path / "b" / "exp1.csv")
    assert max(np.abs(b[f"trajectory.p_ref[{i}]"] - a[f"trajectory.p_ref[{i}]"]).max() for i in (1, 2, 3)) > 1e-2
    rc, _, err = cli(capsys, base + ["--set", "trajectory.speed=0.5", "--out", tmp_path])
    assert rc == 2 and "unknown parameter 'trajectory.speed': the FMU variable is trajectory.square.speed" in err
    rc, _, err = cli(capsys, base + ["--set", "trajectory.lift.accel=0.5", "--out", tmp_path])
    assert rc == 2 and "scenario exp1 follows trajectory.square.*, not trajectory.lift.*" in err


def test_help_shows_every_default_and_the_run_settings():
    sub = build_parser()._subparsers._group_actions[0].choices
    text = sub["run"].format_help()
    for piece in ("(default: fmpy)", "(default: gauss-seidel)", "(default: results)", "(default: csv)",
                  "(default: mass)", "t_end ", "controller ", "trajectory.square.speed"):
        assert piece in text, piece
    assert "(default: " in sub["simulate"].format_help()
    assert "(default: the spec's)" in sub["sweep"].format_help()


def feedthrough_loop(fmus, fmu, sc):
    return scenario_system(sc, fmus).insert(Unit("ft", fmu), "controller.tau[2]", "plant.tau[2]",
                                            input="Float64_continuous_input", output="Float64_continuous_output")


@pytest.mark.parametrize("executor", ["python", "auto"])
def test_an_event_sets_an_input_at_its_time(fmus, third_party, executor):
    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    system = feedthrough_loop(fmus, third_party["Feedthrough"], sc)
    events = [Event(0.0045, "ft", "Float64_discrete_input", 5.0), Event(0.007, "ft", "Float64_discrete_input", -1.0)]
    with pytest.warns(UserWarning):
        sim = CoSimulation(system, sc.h, record=["ft.Float64_discrete_output"], executor=executor, events=events)
    r = sim.run(sc.t_end)
    # set before the step from the first t_n >= 4.5 ms (t = 5 ms), seen from t = 6 ms; the second from t = 8 ms
    expected = [0.0] * 6 + [5.0, 5.0] + [-1.0] * 3
    assert r["ft.Float64_discrete_output"].tolist() == expected


def test_events_that_cannot_be_applied_are_refused_up_front(fmus, third_party):
    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    system = feedthrough_loop(fmus, third_party["Feedthrough"], sc)
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(system, sc.h, events=[Event(0.1, "plant", "m2", 0.0), Event(0.1, "ft", "nope", 1.0),
                                           Event(0.1, "plant", "tau[1]", 1.0), Event(math.inf, "ft", "Int32_input", 1),
                                           Event(0.1, "ft", "Int32_input", 0.5)])
    text = str(info.value)
    for pattern in (r"event 0\.1:plant\.m2=0\.0: plant\.m2 is a fixed parameter; only inputs and tunable",
                    r"event 0\.1:ft\.nope=1\.0: no variable 'nope' in unit 'ft'",
                    r"plant\.tau\[1\] is driven by a connection", r"time inf is not a finite number",
                    r"0\.5 is not an Integer"):
        assert re.search(pattern, text), text


def test_cli_event_syntax_is_checked(fmus, tmp_path, capsys):
    for item, pattern in (("2.0plant.m_load=0", r"expected TIME:INSTANCE\.NAME=VALUE"),
                          ("x:plant.m_load=0", r"expected TIME:INSTANCE\.NAME=VALUE"),
                          ("1:m_load=0", r"name the variable as INSTANCE\.NAME"),
                          ("0.1:plant.m2=30", r"plant\.m2 is a fixed parameter")):
        rc, _, err = cli(capsys, ["run", "exp2", "--stop-time", "0.2", "--event", item, "--out", tmp_path])
        assert rc == 2 and re.search(pattern, err), (item, err)
    rc, _, err = cli(capsys, ["run", "exp2", "--master", "direct", "--event", "1:ft.x=1", "--out", tmp_path])
    assert rc == 2 and "--event needs --master fmpy" in err


def test_the_ssp_file_carries_the_step_and_the_events(fmus, third_party, tmp_path):
    sc = build_scenario("exp2", overrides={"t_end": 0.5, "h": 0.002})
    path = export_ssp(sc, tmp_path / "e.ssp")
    assert read_experiment(path) == (0.0, 0.5, 0.002)
    assert read_events(path) == []
    with pytest.raises(ConfigurationError, match=r"plant\.m2 is a fixed parameter"):
        export_ssp(sc, tmp_path / "f.ssp", events=[Event(0.2, "plant", "m2", 30.0)])


def test_a_controller_variable_named_otherwise_than_its_field_is_set_by_the_fmus_name():
    from arm_app.scenarios import InvalidParameterError, build_scenario

    sc = build_scenario("exp2-estimation", overrides={"controller.estimator": "iv"})
    assert sc.controller.estimator_kind == "iv" and build_scenario("exp2-estimation").controller.estimator_kind != "iv"
    with pytest.raises(InvalidParameterError, match=r"unknown parameter 'controller\.estimator_kind': the FMU "
                                                    r"variable is controller\.estimator$"):
        build_scenario("exp2-estimation", overrides={"controller.estimator_kind": "iv"})
