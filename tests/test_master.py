"""The FMPy master: FMU co-simulation against the direct simulation, structure checks, errors, SSP."""
import copy
import itertools
import math
import re
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.__main__ import main
from arm_app.direct import simulate_continuous, simulate_direct
from arm_app.wiring import COLUMNS
from cosim.results import read_csv
from cosim import master
from cosim.fmu import FmuUnit
from cosim.master import (AlgebraicLoopError, CoSimulation, ConfigurationError, Connection,
                          SimulationError, System, Unit)
from arm_app.scenarios import build_scenario
from arm_app.systems import RECORD, export_ssp, scenario_system, simulate_fmus, simulate_ssp, system_from_ssp

CASES = [("exp1", "mass"), ("exp2", "mass"), ("exp2", "weight"), ("exp2-integral", "weight"),
         ("exp2-integral", "mass")]


def tip_and_tau_errors(a, b):
    tip = max(np.abs(a[f"plant.p[{i}]"] - b[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
    tau = max(np.abs(a[f"controller.tau[{i}]"] - b[f"controller.tau[{i}]"]).max() for i in (1, 2, 3))
    return tip, tau


@pytest.mark.parametrize("name, payload", CASES)
def test_gauss_seidel_equals_direct_simulation(fmus, name, payload):
    sc = build_scenario(name, payload)
    cosim = simulate_fmus(sc, "gauss-seidel")
    tip, tau = tip_and_tau_errors(cosim, simulate_direct(sc))
    assert tip <= 1e-9 and tau <= 1e-6
    assert cosim.dtype.names == tuple(COLUMNS)
    assert np.array_equal(cosim["time"], np.arange(sc.n_steps + 1) * sc.h)   # t = t0 + n h


@pytest.mark.parametrize("name, payload", CASES)
def test_jacobi_equals_direct_simulation_with_one_sample_delay(fmus, name, payload):
    sc = build_scenario(name, payload)
    cosim = simulate_fmus(sc, "jacobi")
    tip, tau = tip_and_tau_errors(cosim, simulate_direct(sc, delay=True))
    assert tip <= 1e-9 and tau <= 1e-6
    # and the delay is real: without it the two differ
    assert tip_and_tau_errors(cosim, simulate_direct(sc))[0] > 1e-5


def test_both_orderings_converge_to_the_continuous_loop_as_h_falls(fmus):
    """Error against a tight solve_ivp reference of the continuous loop falls at least linearly in h."""
    base = build_scenario("exp2-integral", "weight", {"t_end": 1.0})
    ref = simulate_continuous(base, t_eval=np.linspace(0, 1.0, 11), max_step=5e-4)
    errs = {}
    for alg in ("gauss-seidel", "jacobi"):
        for h in (0.01, 0.002, 0.0005):
            sc = replace(base, h=h)
            r = simulate_fmus(sc, alg)
            stride = int(round(0.1 / h))
            errs[alg, h] = max(np.abs(r[f"plant.p[{i}]"][::stride] - ref[f"plant.p[{i}]"]).max() for i in (1, 2, 3))
        # linear convergence: h falls 20x, the error at least 20x / 2 (a factor for the constant)
        assert errs[alg, 0.0005] < errs[alg, 0.01] / 10, errs
    assert errs["gauss-seidel", 0.0005] < 1e-3


# ---------------------------------------------------------------------------- structure checks
def loop_system(fmus):
    return scenario_system(build_scenario("exp2", "mass"), fmus)


def test_valid_system_passes_and_orders_by_feedthrough(fmus):
    system = loop_system(fmus)
    assert system.check() == []
    order = system.order(system.descriptions())
    # the controller's outputs depend on its inputs: it comes after its sources
    assert order.index("controller") > order.index("plant")
    assert order.index("controller") > order.index("trajectory")


def test_every_problem_is_named_and_reported_at_once(fmus):
    system = loop_system(fmus)
    bad = replace(system, connections=system.connections + (
        Connection("plant", "q[9]", "controller", "q[1]"),          # unknown variable (and doubly driven)
        Connection("robot", "q[1]", "controller", "q[2]"),          # unknown unit
        Connection("plant", "tau[1]", "controller", "q[3]"),        # input used as a source
        Connection("plant", "p[1]", "controller", "qd[1]"),         # unit m -> rad/s
        Connection("plant", "q[2]", "controller", "q[1]"),          # q[1] driven twice
    ))
    problems = bad.check()                  # a list of every problem, nothing raised
    assert len(problems) == 5, problems
    text = "\n".join(problems)
    for pattern in (r"connection plant\.q\[9\] -> controller\.q\[1\]: no variable 'q\[9\]' in unit 'plant'",
                    r"connection robot\.q\[1\] -> controller\.q\[2\]: unknown unit 'robot'",
                    r"connection plant\.tau\[1\] -> controller\.q\[3\]: plant\.tau\[1\] is a input, expected an output",
                    r"connection plant\.p\[1\] -> controller\.qd\[1\]: unit m does not match rad/s",
                    r"connection plant\.q\[2\] -> controller\.q\[1\]: controller\.q\[1\] is already driven by "
                    r"plant\.q\[1\] -> controller\.q\[1\]"):
        assert re.search(pattern, text), text


def test_unknown_parameter_names_the_unit(fmus):
    system = loop_system(fmus)
    u = system.unit("plant")
    bad = system.replace_unit("plant", parameters={**u.parameters, "mass_2": 3.0})
    assert bad.check() == ["unit 'plant': no variable 'mass_2' in ArmPlant.fmu"]
    with pytest.raises(ConfigurationError, match=r"unit 'plant': no variable 'mass_2' in ArmPlant\.fmu"):
        CoSimulation(bad, 1e-3)            # the caller of check() raises


def descriptions_with(system, unit, variable, **attributes):
    """The model descriptions of ``system`` with ``attributes`` of one variable changed (on a copy)."""
    mds = system.descriptions()
    mds[unit] = copy.deepcopy(mds[unit])
    for v in mds[unit].modelVariables:
        if v.name == variable:
            for k, value in attributes.items():
                setattr(v, k, value)
    return mds


def test_unconnected_input_without_start_value(fmus):
    system = loop_system(fmus)
    mds = descriptions_with(system, "controller", "a_ref[2]", start=None)
    cut = replace(system, connections=tuple(c for c in system.connections if c.end_var != "a_ref[2]"))
    assert cut.check(mds) == ["unit 'controller': input 'a_ref[2]' is not connected and has no start value"]


def test_algebraic_loop_is_listed(fmus):
    c = fmus["TaskSpaceController"]
    system = System((Unit("a", c), Unit("b", c)),
                    (Connection("a", "e[1]", "b", "p_ref[1]"), Connection("b", "e[1]", "a", "p_ref[1]")))
    problems = system.check()
    assert len(problems) == 1 and "algebraic loop through direct feedthrough" in problems[0]
    with pytest.raises(AlgebraicLoopError) as info:     # from graphlib's CycleError
        system.order(system.descriptions())
    assert problems == info.value.problems
    assert info.value.loop in (["a.e[1] -> b.p_ref[1]", "b.e[1] -> a.p_ref[1]"],
                               ["b.e[1] -> a.p_ref[1]", "a.e[1] -> b.p_ref[1]"])
    assert "algebraic loop through direct feedthrough" in str(info.value)


# ---------------------------------------------------------------------------- errors and cleanup
def test_failing_unit_is_named_with_status_and_message_and_everything_is_freed(fmus, monkeypatch):
    closed = []
    original = FmuUnit.close

    def counting_close(self):
        closed.append(self.name)
        original(self)

    monkeypatch.setattr(FmuUnit, "close", counting_close)
    sc = build_scenario("exp2", "mass", {"t_end": 0.1})
    system = scenario_system(sc, fmus)
    # start the plant with a straight elbow: the controller's Jacobian is singular
    system = system.replace_unit("plant", parameters={**system.unit("plant").parameters, "q0[3]": 0.0})
    with pytest.raises(SimulationError) as info:
        CoSimulation(system, sc.h, record=RECORD).run(sc.t_end)
    msg = str(info.value)
    assert "doStep at t = 0 failed" in msg
    assert re.search(r"controller: fmi2DoStep failed with status 2 \(discard\) at t = 0: .*elbow straight or "
                     r"folded", msg), msg
    assert sorted(closed) == ["controller", "plant", "trajectory"]


def test_non_finite_parameter_fails_setup_naming_the_unit(fmus):
    sc = build_scenario("exp2", "mass", {"t_end": 0.1})
    system = scenario_system(sc, fmus)
    system = system.replace_unit("plant", parameters={**system.unit("plant").parameters, "tau_max[2]": math.nan})
    with pytest.raises(SimulationError, match=r"setup failed:\n  plant: fmi2SetReal failed with status 3 \(error\) "
                                              r"at t = 0: fmi2SetReal: tau_max\[2\] = nan is not finite"):
        CoSimulation(system, sc.h, record=RECORD).run(sc.t_end)


def test_invalid_parameter_fails_setup_naming_the_unit(fmus):
    sc = build_scenario("exp2", "mass", {"t_end": 0.1})
    system = scenario_system(sc, fmus)
    system = system.replace_unit("controller", parameters={**system.unit("controller").parameters,
                                                           "nominal.l2": 0.0})
    with pytest.raises(SimulationError, match=r"setup failed:\n  controller: fmi2SetReal failed with status 3 "
                                              r"\(error\) at t = 0: fmi2SetReal: nominal\.l2 = 0 is below its "
                                              r"minimum \(exclusive\) 0"):
        CoSimulation(system, sc.h, record=RECORD).run(sc.t_end)


@pytest.fixture(scope="session")
def trajectory_copy(tmp_path_factory):
    """The trajectory FMU built again under another model identifier, once per session: two
    different FMU files with one slave module name must not meet in a process (pythonfmu #228)."""
    from arm_app.build import build_variant

    return build_variant("TaskTrajectory", "TaskTrajectoryCopy", tmp_path_factory.mktemp("variant"))


def test_swap_a_unit_through_configuration(fmus, trajectory_copy):
    """Any unit can be replaced by another FMU file of the same interface: here a copy of the
    trajectory FMU built under another model identifier."""
    other = trajectory_copy
    sc = build_scenario("exp2-integral", "weight", {"t_end": 0.5})
    system = scenario_system(sc, fmus, swap={"trajectory": other})
    assert system.unit("trajectory").fmu == other
    assert read_model_description(str(other)).coSimulation.modelIdentifier == "TaskTrajectoryCopy"
    swapped = simulate_fmus(sc, system=system)
    tip, tau = tip_and_tau_errors(swapped, simulate_direct(sc))
    assert tip <= 1e-9 and tau <= 1e-6


# ---------------------------------------------------------------------------- SSP files
@pytest.mark.parametrize("name", ["exp1", "exp2", "exp2-integral"])
def test_ssp_export_is_schema_valid_and_runs_the_same(fmus, tmp_path, name):
    from fmpy.ssp.ssd import read_ssd

    sc = build_scenario(name, "weight", {"t_end": 0.5})
    path = export_ssp(sc, tmp_path / f"{name}.ssp", fmus)
    ssd = read_ssd(str(path))                         # validates against the SSP 1.0 schema
    assert sorted(e.name for e in ssd.system.elements) == ["controller", "plant", "trajectory"]
    assert len(ssd.system.connections) == 18
    a = simulate_ssp(path, sc, "gauss-seidel")
    b = simulate_fmus(sc, "gauss-seidel")
    for col in COLUMNS:
        np.testing.assert_array_equal(a[col], b[col])


def test_ssp_names_another_fmu(fmus, tmp_path, trajectory_copy):
    from arm_app.mapping import fmu_parameters
    from arm_app.wiring import loop_connections
    from cosim.ssp import write_ssp

    other = trajectory_copy
    sc = build_scenario("exp2", "mass", {"t_end": 0.3})
    path = write_ssp(tmp_path / "swapped.ssp", "swapped",
                     {"plant": fmus["ArmPlant"], "controller": fmus["TaskSpaceController"], "trajectory": other},
                     fmu_parameters(sc), 0.0, sc.t_end, loop_connections())
    with __import__("tempfile").TemporaryDirectory() as d:
        system = system_from_ssp(path, d)
        assert system.unit("trajectory").fmu.name == "TaskTrajectoryCopy.fmu"
    r = simulate_ssp(path, sc)
    assert tip_and_tau_errors(r, simulate_direct(sc))[0] <= 1e-9


def test_ssp_holds_each_fmu_file_once_and_keeps_files_of_one_name_apart(fmus, tmp_path):
    """Three components of one FMU file: one archive entry. Two different files of the same name: two entries,
    each component naming its own."""
    import shutil
    import zipfile

    from cosim.ssp import write_ssp

    traj = fmus["TaskTrajectory"]
    one = write_ssp(tmp_path / "one.ssp", "one", {n: traj for n in "abc"}, {}, connections=[])
    with zipfile.ZipFile(one) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/TaskTrajectory.fmu"]
    (tmp_path / "other").mkdir()
    copy = shutil.copy(fmus["ArmPlant"], tmp_path / "other" / "TaskTrajectory.fmu")    # another file, same name
    two = write_ssp(tmp_path / "two.ssp", "two", {"a": traj, "b": copy, "c": traj}, {}, connections=[])
    with zipfile.ZipFile(two) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/TaskTrajectory-2.fmu",
                                        "resources/TaskTrajectory.fmu"]
        assert z.read("resources/TaskTrajectory-2.fmu") == open(copy, "rb").read()
    with __import__("tempfile").TemporaryDirectory() as d:
        system = system_from_ssp(two, d)
        assert [system.unit(n).fmu.name for n in "abc"] == ["TaskTrajectory.fmu", "TaskTrajectory-2.fmu",
                                                             "TaskTrajectory.fmu"]


def test_cli_fmpy_master_writes_the_same_csv_as_direct(fmus, tmp_path):
    assert main(["run", "exp2-integral", "--master", "fmpy", "--payload", "weight", "--out", str(tmp_path / "f"),
                 "--set", "t_end=0.3", "--set", "plant.m_load=15"]) == 0
    assert main(["run", "exp2-integral", "--master", "direct", "--payload", "weight", "--out", str(tmp_path / "d"),
                 "--set", "t_end=0.3", "--set", "plant.m_load=15"]) == 0
    a, b = read_csv(tmp_path / "f" / "exp2-integral.csv"), read_csv(tmp_path / "d" / "exp2-integral.csv")
    assert a.dtype.names == b.dtype.names == tuple(COLUMNS)
    assert tip_and_tau_errors(a, b)[0] <= 1e-9


def test_cli_export_and_run_ssp(fmus, tmp_path):
    ssp = tmp_path / "e.ssp"
    assert main(["export-ssp", "exp2", str(ssp), "--payload", "weight", "--set", "t_end=0.3"]) == 0
    assert main(["run", "--master", "fmpy", "--algorithm", "jacobi", "--ssp", str(ssp), "--set", "t_end=0.3",
                 "--out", str(tmp_path)]) == 0
    r = read_csv(tmp_path / "e.csv")          # named after the SSP file
    sc = build_scenario("exp2", "weight", {"t_end": 0.3})
    assert tip_and_tau_errors(r, simulate_direct(sc, delay=True))[0] <= 1e-9


def test_cli_validate(fmus, capsys):
    assert main(["validate"]) == 0
    out = capsys.readouterr().out
    assert "ArmPlant: 0 problem(s)" in out and "TaskTrajectory: 0 problem(s)" in out


# ---------------------------------------------------------------------------- algorithms, observers, fatal
@pytest.mark.parametrize("algorithm, delay", [("gauss-seidel", False), ("jacobi", True)])
def test_both_algorithms_equal_the_direct_simulation_to_the_bit(fmus, algorithm, delay):
    sc = build_scenario("exp2-integral", "mass", {"t_end": 0.5})
    cosim, direct = simulate_fmus(sc, algorithm), simulate_direct(sc, delay=delay)
    for col in COLUMNS:
        assert np.array_equal(cosim[col], direct[col]), col


def test_a_third_algorithm_needs_no_change_to_the_loop(fmus):
    """An algorithm is a subclass over the exchange plan: here Gauss-Seidel with every output read
    again after the inputs are set (a redundant read: the same values), counting its steps."""
    from cosim.master import Algorithm, GaussSeidel

    class ReadTwice(Algorithm):
        name = "read-twice"
        steps = 0

        def sequence(self, plan):
            return GaussSeidel().sequence(plan) + list(plan.reads.values())

        def step(self, t, h):
            self.steps += 1
            super().step(t, h)

    sc = build_scenario("exp2", "mass", {"t_end": 0.2})
    alg = ReadTwice()
    r = CoSimulation(scenario_system(sc, fmus), sc.h, alg, record=RECORD).run(sc.t_end)
    assert alg.steps == sc.n_steps == 200
    for col in COLUMNS:
        assert np.array_equal(r[col], simulate_direct(sc)[col]), col


def test_observers_see_every_communication_point_and_the_end(fmus):
    from cosim.results import Observer

    class Log(Observer):
        def __init__(self):
            self.events = []

        def started(self, names, n_rows):
            self.events.append(("started", tuple(names), n_rows))

        def observe(self, time, values):
            self.events.append(("observe", time, len(values)))

        def finished(self):
            self.events.append(("finished",))

    sc = build_scenario("exp2", "mass", {"t_end": 0.01})
    log = Log()
    assert CoSimulation(scenario_system(sc, fmus), sc.h, record=RECORD).run(sc.t_end, observers=[log]) is None
    assert log.events[0] == ("started", tuple(COLUMNS), 11)
    assert [e[1] for e in log.events[1:-1]] == [n * 1e-3 for n in range(11)]
    assert {e[2] for e in log.events[1:-1]} == {len(RECORD)} and log.events[-1] == ("finished",)


def test_start_up_sets_parameters_before_and_inputs_inside_initialisation_mode(fmus):
    unit = FmuUnit(fmus["TaskSpaceController"], "controller")
    calls = []
    for name in ("setupExperiment", "enterInitializationMode", "exitInitializationMode", "setReal", "setBoolean"):
        original = getattr(unit.fmu, name)
        setattr(unit.fmu, name, lambda *a, _n=name, _f=original, **k: (calls.append(_n), _f(*a, **k))[1])
    try:
        unit.initialize(0.0, 1.0, {"zeta_min": 0.9, "integral[1]": True, "q[1]": 0.1})    # q[1] is an input
    finally:
        unit.close()
    assert calls == ["setupExperiment", "setReal", "setBoolean", "enterInitializationMode", "setReal",
                     "exitInitializationMode"]


def test_a_fatal_unit_is_abandoned_and_the_others_are_freed(fmus, monkeypatch):
    """After fmi2Fatal FMI 2.0 allows no call on the unit: no terminate, no free; the others are cleaned up."""
    from fmpy.fmi2 import FMU2Slave

    calls = []
    for name in ("terminate", "freeInstance"):
        original = getattr(FMU2Slave, name)
        monkeypatch.setattr(FMU2Slave, name, lambda self, _n=name, _f=original: (calls.append((_n, self.instanceName)),
                                                                                  _f(self))[1])
    original_raw_calls = master.raw_calls

    def raw_calls(unit):             # the controller's fmi2DoStep returns fmi2Fatal from t = 0.003
        raw = original_raw_calls(unit)
        if unit.name != "controller":
            return raw
        return replace(raw, do_step=lambda c, t, h, flag: 4 if t >= 0.0025 else raw.do_step(c, t, h, flag))

    monkeypatch.setattr(master, "raw_calls", raw_calls)
    sc = build_scenario("exp2", "mass", {"t_end": 0.01})
    with pytest.raises(SimulationError, match=r"doStep at t = 0\.003 failed:\n  controller: fmi2DoStep failed with "
                                              r"status 4 \(fatal\) at t = 0\.003; the instance is abandoned"):
        CoSimulation(scenario_system(sc, fmus), sc.h, record=RECORD).run(sc.t_end)
    assert sorted(calls) == [("freeInstance", "plant"), ("freeInstance", "trajectory"), ("terminate", "plant"),
                             ("terminate", "trajectory")]


def test_values_are_checked_against_declared_bounds(fmus):
    system = loop_system(fmus)
    mds = descriptions_with(system, "plant", "substeps", min="1", max="100")
    u = system.unit("plant")
    assert system.replace_unit("plant", parameters={**u.parameters, "substeps": 100}).check(mds) == []
    for value, word in ((101, "above the declared max 100"), (0, "below the declared min 1")):
        bad = system.replace_unit("plant", parameters={**u.parameters, "substeps": value})
        assert bad.check(mds) == [f"unit 'plant': substeps = {value} is {word}"]
    big = system.replace_unit("plant", parameters={**u.parameters, "substeps": 2**31})
    assert big.check() == [f"unit 'plant': substeps = {2**31} is outside the 32-bit range of an Integer"]


def test_the_control_law_is_evaluated_once_per_new_argument(fmus, monkeypatch):
    """Gauss-Seidel: once per communication point (the doStep reuses the output read at the same inputs).
    Jacobi without a controller state that changes (exp2): once per communication point as well, the
    output read after doStep is the doStep's own (the same inputs, the same state). Jacobi with integral
    action (exp2-integral): twice per step, at two different arguments: the output read after doStep is
    the law at the previous inputs with the advanced integral, tau(x_n, r_n, z_{n+1}); the next doStep
    needs the law at the new inputs, tau(x_{n+1}, r_{n+1}, z_{n+1}), for the integral's anti-windup test.
    No two successive evaluations have the same argument (inputs and integral)."""
    from fmu_controller.controller import TaskSpaceControllerCore, same_floats

    calls = []
    original = TaskSpaceControllerCore.output

    def counted(self, *a):
        calls.append((a, self.z))
        return original(self, *a)

    monkeypatch.setattr(TaskSpaceControllerCore, "output", counted)
    for scenario, algorithm in itertools.product(("exp2", "exp2-integral"), ("gauss-seidel", "jacobi")):
        sc = build_scenario(scenario, "mass", {"t_end": 0.05})
        calls.clear()
        simulate_fmus(sc, algorithm, scenario_system(sc, fmus))
        assert all(a != b for a, b in zip(calls, calls[1:])), (scenario, algorithm)
        if algorithm == "gauss-seidel":
            assert len(calls) == sc.n_steps + 1, scenario
        elif scenario == "exp2":
            assert len(calls) == sc.n_steps, scenario
        else:
            # the integral advances until anti-windup holds it (from about 32 ms, while the lift saturates)
            z = [z for _, z in calls]
            changed = sum(not same_floats(a, b) for a, b in zip(z, z[1:]))
            assert 20 <= changed < sc.n_steps and len(calls) == sc.n_steps + changed
