"""Timed events through the FMUs: the payload picked up and put down during a run (exp2-pick-place)."""
import numpy as np
import pytest

from cosim.__main__ import main
from cosim.direct import simulate_direct
from cosim.fmu import read_description
from cosim.master import ConfigurationError, CoSimulation, Event, SimulationError
from cosim.results import deviation, read_result
from cosim.scenarios import PICK_MASS, PICK_TIME, PLACE_TIME, build_scenario
from cosim.ssp import read_events
from cosim.systems import RECORD, export_ssp, scenario_system, simulate_fmus


@pytest.fixture(scope="module")
def pick_place(fmus):
    sc = build_scenario("exp2-pick-place")
    return sc, simulate_fmus(sc)


def test_the_plant_payload_is_tunable_and_the_rest_fixed(fmus):
    md = {v.name: v for v in read_description(fmus["ArmPlant"]).modelVariables}
    assert md["m_load"].variability == "tunable"
    assert md["m2"].variability == "fixed" and md["load_model"].variability == "fixed"


def test_pick_and_place_through_the_fmus_equals_the_direct_simulation_to_the_bit(pick_place):
    sc, fmu = pick_place
    assert sc.events == ((PICK_TIME, "plant", "m_load", PICK_MASS), (PLACE_TIME, "plant", "m_load", 0.0))
    direct = simulate_direct(sc)
    for name in direct.dtype.names:
        assert np.array_equal(fmu[name], direct[name]), name


def test_the_payload_changes_the_lift_where_it_is_picked_up_and_put_down(pick_place):
    sc, r = pick_place
    dz, t = np.abs(deviation(r)[:, 2]), r["time"]
    before = dz[t <= PICK_TIME].max()
    after_pick = dz[(t > PICK_TIME) & (t < PICK_TIME + 0.75)].max()
    settled = dz[(t > PLACE_TIME - 0.5) & (t <= PLACE_TIME)].max()
    after_place = dz[(t > PLACE_TIME) & (t < PLACE_TIME + 0.5)].max()
    assert before < 1e-3 and settled < 1e-4, (before, settled)       # m, on the path without a change
    assert after_pick > 5e-3 and after_place > 5e-3, (after_pick, after_place)
    reference = simulate_fmus(build_scenario("exp2-estimation", overrides={"plant.m_load": 0.0}))
    assert np.array_equal(r["plant.p[3]"][t <= PICK_TIME], reference["plant.p[3]"][t <= PICK_TIME])


def test_the_cli_event_is_the_scenario_event(fmus, pick_place, tmp_path, capsys):
    sc, r = pick_place
    argv = ["run", "exp2-estimation", "--set", "plant.m_load=0", "--event", f"{PICK_TIME}:plant.m_load={PICK_MASS}",
            "--event", f"{PLACE_TIME}:plant.m_load=0", "--out", str(tmp_path)]
    assert main(argv) == 0, capsys.readouterr().err
    cli = read_result(tmp_path / "exp2-estimation.csv")
    for name in RECORD:
        assert np.array_equal(cli[name], r[name]), name


def test_the_cli_runs_the_scenarios_own_events(fmus, pick_place, tmp_path, capsys):
    sc, r = pick_place
    assert main(["run", "exp2-pick-place", "--out", str(tmp_path)]) == 0, capsys.readouterr().err
    cli = read_result(tmp_path / "exp2-pick-place.csv")
    for name in RECORD:
        assert np.array_equal(cli[name], r[name]), name


def test_the_ssp_file_carries_the_events_and_runs_the_same(fmus, pick_place, tmp_path, capsys):
    sc, r = pick_place
    path = export_ssp(sc, tmp_path / "pick.ssp")
    assert read_events(path) == [(PICK_TIME, "plant", "m_load", PICK_MASS), (PLACE_TIME, "plant", "m_load", 0.0)]
    assert main(["run", "--ssp", str(path), "--out", str(tmp_path)]) == 0, capsys.readouterr().err
    again = read_result(tmp_path / "pick.csv")
    for name in RECORD:
        assert np.array_equal(again[name], r[name]), name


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
