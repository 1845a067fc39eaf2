"""Units of a third party in the closed loop: variables without units, inserted into connections."""
import re
from pathlib import Path

import numpy as np
import pytest

import third_party_units
from cosim.fmu import read_description
from cosim.master import ConfigurationError, CoSimulation, Connection, System, Unit, UnitWarning
from arm_app.scenarios import build_scenario
from arm_app.systems import RECORD, scenario_system

REFERENCE_FMUS = Path("/work/hosts/reference-fmus")     # built offline from Reference-FMUs' CMake, if present


@pytest.fixture(scope="module")
def third_party(tmp_path_factory):
    out = tmp_path_factory.mktemp("third_party")
    return {name: third_party_units.build(name, out) for name in ("LowPass", "Feedthrough")}


def run(system, sc):
    return CoSimulation(system, sc.h, record=RECORD).run(sc.t_end)


@pytest.fixture(scope="module")
def exp2(fmus):
    sc = build_scenario("exp2", overrides={"t_end": 0.5})
    return sc, run(scenario_system(sc, fmus), sc)


def test_a_filter_without_units_is_inserted_with_a_warning_per_connection(fmus, third_party, exp2):
    sc, plain = exp2
    system = scenario_system(sc, fmus).insert(Unit("lowpass", third_party["LowPass"], {"T": 0.0}),
                                              "controller.tau", "plant.tau", input="u", output="y")
    assert system.check() == []
    assert len(system.connections) == 18 + 3
    with pytest.warns(UnitWarning) as caught:
        result = run(system, sc)
    messages = [str(w.message) for w in caught if w.category is UnitWarning]
    assert len(messages) == 6, messages
    assert "connection controller.tau[1] -> lowpass.u[1]: lowpass.u[1] declares no unit (controller.tau[1] " \
           "is N.m); connected as N.m" in messages
    assert "connection lowpass.y[3] -> plant.tau[3]: lowpass.y[3] declares no unit (plant.tau[3] is N.m); " \
           "connected as N.m" in messages
    for name in RECORD:                 # T = 0 passes the torque through: the same loop to the bit
        assert np.array_equal(result[name], plain[name]), name


def test_a_filter_with_a_time_constant_changes_the_loop(fmus, third_party, exp2):
    sc, plain = exp2
    system = scenario_system(sc, fmus).insert(Unit("lowpass", third_party["LowPass"], {"T": 0.02}),
                                              "controller.tau", "plant.tau", input="u", output="y")
    with pytest.warns(UnitWarning) as caught:
        result = run(system, sc)
    assert sum("lowpass.u[2] declares no unit" in str(w.message) for w in caught) == 1
    dz = np.abs(result["plant.p[3]"] - plain["plant.p[3]"]).max()
    assert 1e-4 < dz < 0.1, dz          # lagged torque: a visibly different, still bounded, lift


def feedthrough_candidates(third_party):
    yield "written here", third_party["Feedthrough"]
    for path in sorted(REFERENCE_FMUS.rglob("Feedthrough.fmu")) if REFERENCE_FMUS.is_dir() else ():
        if read_description(path).fmiVersion == "2.0":
            yield "Reference-FMUs", path


def test_feedthrough_inserted_into_one_joint_passes_the_torque_unchanged(fmus, third_party, exp2):
    sc, plain = exp2
    for origin, fmu in feedthrough_candidates(third_party):
        system = scenario_system(sc, fmus).insert(Unit("feedthrough", fmu), "controller.tau[2]", "plant.tau[2]",
                                                  input="Float64_continuous_input",
                                                  output="Float64_continuous_output")
        with pytest.warns(UnitWarning) as caught:
            result = run(system, sc)
        assert [str(w.message) for w in caught] == [
            "connection controller.tau[2] -> feedthrough.Float64_continuous_input: feedthrough.Float64_continuous_"
            "input declares no unit (controller.tau[2] is N.m); connected as N.m",
            "connection feedthrough.Float64_continuous_output -> plant.tau[2]: feedthrough.Float64_continuous_"
            "output declares no unit (plant.tau[2] is N.m); connected as N.m"]
        for name in RECORD:
            assert np.array_equal(result[name], plain[name]), (origin, name)


def test_different_declared_units_are_refused_with_the_way_to_override(fmus):
    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    system = scenario_system(sc, fmus)
    wrong = System(system.units, tuple(c for c in system.connections if str(c) != "trajectory.a_ref[3] -> "
                                       "controller.a_ref[3]") + (Connection("plant", "qd[3]", "controller",
                                                                            "a_ref[3]"),))
    with pytest.raises(ConfigurationError, match=re.escape(
            "connection plant.qd[3] -> controller.a_ref[3]: unit rad/s does not match m/s2; if the values are "
            "compatible, connect with Connection(..., check_units=False)")):
        CoSimulation(wrong, sc.h)
    forced = System(wrong.units, wrong.connections[:-1] + (Connection("plant", "qd[3]", "controller", "a_ref[3]",
                                                                      check_units=False),))
    assert forced.check() == []


def test_connect_and_insert_name_what_is_wrong(fmus, third_party):
    system = scenario_system(build_scenario("exp2"), fmus)
    lowpass = Unit("lowpass", third_party["LowPass"])
    with pytest.raises(ConfigurationError, match=r"no connection controller\.tau\[1\] -> plant\.qd\[1\] to "
                                                 r"insert 'lowpass' into"):
        system.insert(lowpass, "controller.tau", "plant.qd", input="u", output="y")
    with pytest.raises(ConfigurationError, match=r"'controller\.torque': no variable 'torque' nor torque\[1\]"):
        system.insert(lowpass, "controller.torque", "plant.tau", input="u", output="y")
    with pytest.raises(ConfigurationError, match=r"'robot\.q': no unit 'robot' \(units: plant, controller, "
                                                 r"trajectory\)"):
        system.connect("robot.q", "controller.q")
    with pytest.raises(ConfigurationError, match=r"cannot connect plant\.q \(3 elements\) to controller\.q\[1\] "
                                                 r"\(1 elements\)"):
        system.connect("plant.q", "controller.q[1]")
    with pytest.raises(ConfigurationError, match=r"unit name 'plant' is already used"):
        system.insert(Unit("plant", third_party["LowPass"]), "controller.tau", "plant.tau", input="u", output="y")
    with pytest.raises(ConfigurationError, match=r"'plant': expected UNIT\.VARIABLE"):
        system.connect("plant", "controller.q")


def test_connect_builds_the_loop_by_vector_names(fmus):
    full = scenario_system(build_scenario("exp2"), fmus)
    system = System(full.units, ())
    for a, b in (("plant.q", "controller.q"), ("plant.qd", "controller.qd"), ("controller.tau", "plant.tau"),
                 ("trajectory.p_ref", "controller.p_ref"), ("trajectory.v_ref", "controller.v_ref"),
                 ("trajectory.a_ref", "controller.a_ref")):
        system = system.connect(a, b)
    assert set(system.connections) == set(full.connections)
    assert system.check() == []
