"""Timed events through the FMUs: the plant's gripper closing on a payload and opening during a run
(exp2-pick-place), and a tunable parameter set during a run."""
import zipfile
from dataclasses import replace
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.__main__ import main
from arm_app.direct import simulate_direct
from cosim.fmu import read_description
from cosim.master import ConfigurationError, CoSimulation, Event, SimulationError
from arm_app.wiring import deviation
from cosim.results import read_result
from arm_app.scenarios import PICK_MASS, PICK_PLACE_EVENTS, PICK_TIME, PLACE_TIME, build_scenario
from cosim.ssp import NS, SSD_NAME, read_events
from arm_app.systems import RECORD, export_ssp, scenario_system, simulate_fmus

CLI_EVENTS = ["--event", "0:plant.grip=0", "--event", f"{PICK_TIME}:plant.grip=1", "--event",
              f"{PLACE_TIME}:plant.grip=0"]


def ssp_connections(path) -> list[tuple[str, str, str, str]]:
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read(SSD_NAME))
    return [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in root.iter(f"{{{NS['ssd']}}}Connection")]


@pytest.fixture(scope="module")
def pick_place(fmus):
    sc = build_scenario("exp2-pick-place")
    return sc, simulate_fmus(sc)


def test_the_plant_payload_is_tunable_the_gripper_an_input_and_the_rest_fixed(fmus):
    md = {v.name: v for v in read_description(fmus["ArmPlant"]).modelVariables}
    assert md["m_load"].variability == "tunable"
    assert md["grip"].causality == "input" and md["grip"].start == "1.0"
    assert md["m2"].variability == "fixed" and md["load_model"].variability == "fixed"


def test_the_schedule_is_the_scenario_events_on_the_unconnected_gripper_input(fmus, pick_place):
    sc, _ = pick_place
    assert sc.events == PICK_PLACE_EVENTS == ((0.0, "plant", "grip", 0.0), (PICK_TIME, "plant", "grip", 1.0),
                                              (PLACE_TIME, "plant", "grip", 0.0))
    assert sc.plant.m_load == PICK_MASS
    system = scenario_system(sc, fmus)
    assert not [c for c in system.connections if (c.end_unit, c.end_var) == ("plant", "grip")]
    driven = system.connect("controller.tau[1]", "plant.grip", check_units=False)
    with pytest.raises(ConfigurationError, match=r"event 0\.5:plant\.grip=1\.0: plant\.grip is driven by a "
                                                 r"connection"):
        CoSimulation(driven, sc.h, events=[Event(PICK_TIME, "plant", "grip", 1.0)])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_pick_and_place_through_the_fmus_equals_the_direct_simulation_to_the_bit(pick_place, algorithm):
    sc, gs = pick_place
    fmu = gs if algorithm == "gauss-seidel" else simulate_fmus(sc, algorithm)
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    assert direct.dtype.names == ("time", *RECORD)
    for name in direct.dtype.names:
        assert np.array_equal(fmu[name], direct[name]), name


def test_the_open_gripper_is_the_arm_without_payload_and_the_capture_changes_the_lift(pick_place):
    sc, r = pick_place
    dz, t = np.abs(deviation(r)[:, 2]), r["time"]
    # until the gripper closes the arm carries nothing: the run of the same scenario without payload or events
    empty = simulate_fmus(replace(build_scenario("exp2-pick-place", overrides={"plant.m_load": 0.0}), events=()))
    until = t <= PICK_TIME + 1e-12
    for name in RECORD:
        assert np.array_equal(r[name][until], empty[name][until]), name
    assert not np.array_equal(r["plant.p[3]"], empty["plant.p[3]"])
    n = int(round(PICK_TIME / sc.h))
    # the capture of the resting 20 kg during the lift slows the shoulder at once (momentum conserved)
    assert r["plant.qd[2]"][n + 1] < 0.7 * r["plant.qd[2]"][n], (r["plant.qd[2]"][n], r["plant.qd[2]"][n + 1])
    before = dz[t <= PICK_TIME].max()
    after_pick = dz[(t > PICK_TIME) & (t < PICK_TIME + 0.75)].max()
    settled = dz[(t > PLACE_TIME - 0.5) & (t <= PLACE_TIME)].max()
    after_place = dz[(t > PLACE_TIME) & (t < PLACE_TIME + 0.5)].max()
    assert before < 1e-3 and settled < 1e-4, (before, settled)       # m, on the path without a change
    assert after_pick > 5e-3 and after_place > 5e-3, (after_pick, after_place)


def test_the_cli_runs_the_scenario_events_and_its_own_events_are_the_same(fmus, pick_place, tmp_path, capsys):
    sc, r = pick_place
    assert main(["run", "exp2-pick-place", "--out", str(tmp_path / "scenario")]) == 0, capsys.readouterr().err
    # the same loop from exp2-estimation's: the estimator's settings, the end time and the gripper's events
    argv = ["run", "exp2-estimation", "--set", "controller.estimator=iv", "--set",
            "controller.estimator_bandwidth=15", "--set", "t_end=5", *CLI_EVENTS, "--out", str(tmp_path / "cli")]
    assert main(argv) == 0, capsys.readouterr().err
    for got in (read_result(tmp_path / "scenario" / "exp2-pick-place.csv"),
                read_result(tmp_path / "cli" / "exp2-estimation.csv")):
        for name in RECORD:
            assert np.array_equal(got[name], r[name]), name


def test_the_cli_runs_the_scenarios_own_events(fmus, pick_place, tmp_path, capsys):
    sc, r = pick_place
    assert main(["run", "exp2-pick-place", "--out", str(tmp_path)]) == 0, capsys.readouterr().err
    cli = read_result(tmp_path / "exp2-pick-place.csv")
    for name in RECORD:
        assert np.array_equal(cli[name], r[name]), name


def test_the_ssp_file_carries_the_events_and_runs_the_same(fmus, pick_place, tmp_path, capsys):
    """The events on the input plant.grip are a signal source unit of the file (tests/test_sources.py), not in the
    annotation: run --ssp applies them once."""
    sc, r = pick_place
    path = export_ssp(sc, tmp_path / "pick.ssp")
    assert read_events(path) == []
    assert ("events", "plant.grip", "plant", "grip") in ssp_connections(path)
    assert main(["run", "--ssp", str(path), "--out", str(tmp_path)]) == 0, capsys.readouterr().err
    again = read_result(tmp_path / "pick.csv")
    for name in RECORD:
        assert np.array_equal(again[name], r[name]), name


def test_a_payload_set_by_a_tunable_parameter_event_acts_through_the_fmus_as_in_the_direct_simulation(fmus,
                                                                                                     tmp_path):
    """An event on the tunable m_load: the payload appears at the tip with the tip's velocity (no capture)."""
    sc = replace(build_scenario("exp2-estimation", overrides={"plant.m_load": 0.0, "t_end": 1.0}),
                 events=((PICK_TIME, "plant", "m_load", PICK_MASS),))
    fmu, direct = simulate_fmus(sc), simulate_direct(sc)
    for name in direct.dtype.names:
        assert np.array_equal(fmu[name], direct[name]), name
    argv = ["run", "exp2-estimation", "--set", "plant.m_load=0", "--set", "t_end=1", "--event",
            f"{PICK_TIME}:plant.m_load={PICK_MASS}", "--out", str(tmp_path)]
    assert main(argv) == 0
    cli = read_result(tmp_path / "exp2-estimation.csv")
    for name in RECORD:
        assert np.array_equal(cli[name], fmu[name]), name


def test_a_fixed_parameter_set_in_step_mode_is_still_refused(fmus):
    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    system = scenario_system(sc, fmus)
    with pytest.raises(Exception, match=r"plant\.m2 is a fixed parameter; only inputs and tunable parameters"):
        CoSimulation(system, sc.h, events=[Event(0.005, "plant", "m2", 30.0)])


def test_an_invalid_tunable_value_is_refused_up_front_and_by_the_fmu(fmus):
    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    with pytest.raises(ConfigurationError, match=r"event 0\.005:plant\.m_load=-1\.0: -1\.0 is below the declared "
                                                 r"min 0"):
        CoSimulation(scenario_system(sc, fmus), sc.h, events=[Event(0.005, "plant", "m_load", -1.0)])
    sim = CoSimulation(scenario_system(sc, fmus), sc.h, record=["plant.p[3]"],
                       events=[Event(0.005, "plant", "m_load", 5.0)])
    sim.events = [Event(0.005, "plant", "m_load", float("nan"))]       # past the master's check: the FMU refuses
    # the FMU's C glue refuses it with fmi2Error, naming the value; the master names the event
    with pytest.raises(SimulationError, match=r"an event failed at t = 0\.005:\n  plant: event 0\.005:plant\.m_load="
                                              r"nan: fmi2SetReal failed with status 3 \(error\) at t = 0\.005: "
                                              r"fmi2SetReal: m_load = nan is not finite"):
        sim.run(sc.t_end)


def test_a_tunable_payload_set_in_step_mode_acts_and_is_saved_in_the_fmu_state(fmus):
    from cosim.fmu import FmuUnit

    with FmuUnit(fmus["ArmPlant"], "a") as a, FmuUnit(fmus["ArmPlant"], "b") as b:
        for u in (a, b):
            u.initialize(0.0, 1.0)
            u.set({"tau[2]": 300.0})
            u.step(0.0, 1e-3)
        a.set({"m_load": 20.0})
        assert a.errors() == [] and a.get(["m_load"]) == [20.0]
        blob = a.serialize_state(a.get_state())
        for u in (a, b):
            u.step(1e-3, 1e-3)
        assert a.get(["qd[2]"])[0] < b.get(["qd[2]"])[0]         # the payload slows the shoulder
        with FmuUnit(fmus["ArmPlant"], "fresh") as fresh:
            fresh.initialize(0.0, 1.0)
            fresh.set_state(fresh.deserialize_state(blob))
            assert fresh.get(["m_load"]) == [20.0]
            fresh.set({"tau[2]": 300.0})
            fresh.step(1e-3, 1e-3)
            assert fresh.get(["q[2]", "qd[2]"]) == a.get(["q[2]", "qd[2]"])


def test_a_tunable_value_out_of_its_range_is_refused_in_step_mode_and_the_run_goes_on(fmus):
    from fmpy.fmi1 import FMICallException

    from cosim.fmu import FmuUnit

    with FmuUnit(fmus["ArmPlant"], "a", logging_on=False) as a, FmuUnit(fmus["ArmPlant"], "b") as b:
        for u in (a, b):
            u.initialize(0.0, 1.0)
            u.step(0.0, 1e-3)
        with pytest.raises(FMICallException, match=r"status 3 \(error\)"):
            a.set({"m_load": -5.0})
        assert "fmi2SetReal: m_load = -5 is below its minimum 0" in a.errors()[-1]
        assert a.get(["m_load"]) == [0.0]       # the old value kept
        for u in (a, b):
            u.step(1e-3, 1e-3)
        assert a.get(["q[2]", "qd[2]"]) == b.get(["q[2]", "qd[2]"])


def test_export_ssp_says_that_other_masters_run_the_file_without_its_parameter_events(fmus, tmp_path, capsys):
    argv = ["export-ssp", "exp2-pick-place", str(tmp_path / "pick.ssp"), "--event", "1:plant.m_load=5",
            "--event", "2:plant.m_load=20"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "the file's 2 timed event(s) on tunable parameters are in its org.cosim.events annotation" in err
    assert "other SSP masters (OMSimulator, ecos, libcosim) run the file without them" in err
    assert read_events(tmp_path / "pick.ssp") == [(1.0, "plant", "m_load", 5.0), (2.0, "plant", "m_load", 20.0)]
    for name in ("exp2-pick-place", "exp2"):         # events on inputs only, or none: nothing to say
        assert main(["export-ssp", name, str(tmp_path / f"{name}.ssp")]) == 0
        assert "timed event" not in capsys.readouterr().err
