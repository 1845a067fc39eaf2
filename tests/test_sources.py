"""Timed events on inputs as a signal source unit (:mod:`arm_app.sources`): the exported file, run by our master with
the source as an ordinary unit, is the run with the events to the bit (Gauss-Seidel and Jacobi); the source's outputs
follow the master's event rule at every communication point (Real, Integer and Boolean); it is a conforming FMI 2.0
co-simulation FMU (FMPy's validation, the FMU Compliance Checker) that refuses a bad schedule and a changed step."""
import os
import re
import subprocess
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cosim.fmu import FmuUnit
from cosim.master import Event, event_step
from arm_app.scenarios import build_scenario
from arm_app.sources import Signal, build_source
from cosim.ssp import read_events
from arm_app.systems import export_ssp, scenario_system, simulate_fmus, simulate_ssp

ALGORITHMS = ("gauss-seidel", "jacobi")


def c_units():
    """The C plant and trajectory (the C TaskSpaceController has no IV estimator: exp2-pick-place's stays pythonfmu)."""
    from arm_app import build_c

    c = build_c.ensure_built()
    return {"plant": c["ArmPlant"], "trajectory": c["TaskTrajectory"]}


def assert_same(a, b):
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("units", ["pythonfmu", "c"])
def test_the_exported_pick_and_place_runs_as_its_events_to_the_bit(fmus, tmp_path, units, algorithm):
    sc = build_scenario("exp2-pick-place")
    swap = c_units() if units == "c" else None
    path = export_ssp(sc, tmp_path / "pick.ssp", fmus, swap=swap)
    assert read_events(path) == []                       # the gripper's events are the source's, not annotated
    with_events = simulate_fmus(sc, algorithm, scenario_system(sc, fmus, swap))
    assert_same(simulate_ssp(path, sc, algorithm), with_events)
    without = simulate_fmus(sc, algorithm, scenario_system(sc, fmus, swap), events=[])
    assert np.max(np.abs(without["plant.p[3]"] - with_events["plant.p[3]"])) > 0.03      # m: the events act


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_events_off_the_grid_together_and_on_a_parameter_export_to_the_same_run(fmus, tmp_path, algorithm):
    """Events on plant.grip before the start, within the master's tolerance after a communication point, just past
    it, two at one step (the later given wins) and after the end; one on the tunable m_load stays annotated."""
    sc = build_scenario("exp2", overrides={"t_end": 1.0})
    h = sc.h
    events = [Event(-0.5, "plant", "grip", 0.0), Event(0.25 + 0.5e-9 * h, "plant", "grip", 1.0),
              Event(0.4 + 2e-9 * h, "plant", "grip", 0.0), Event(0.6, "plant", "grip", 1.0),
              Event(0.6, "plant", "grip", 0.0), Event(0.8003, "plant", "grip", 1.0), Event(1.5, "plant", "grip", 0.0),
              Event(0.7, "plant", "m_load", 5.0)]
    path = export_ssp(sc, tmp_path / "e.ssp", fmus, events=events)
    assert read_events(path) == [(0.7, "plant", "m_load", 5.0)]
    with_events = simulate_fmus(sc, algorithm, events=events)
    assert_same(simulate_ssp(path, sc, algorithm), with_events)
    grip_only = simulate_fmus(sc, algorithm, events=events[-1:])
    assert np.max(np.abs(grip_only["plant.p[3]"] - with_events["plant.p[3]"])) > 1e-3


def rule(sig: Signal, t0: float, h: float, n: int):
    """The value the master's events give the input for the step from t_n (before a step: those at or before t0)."""
    value = sig.values[0]
    for t, v in zip(sig.times, sig.values[1:]):
        if (t <= t0) if n == 0 else (event_step(t, t0, h) <= n):
            value = v
    return value


T0, H = 0.3, 0.1
SIGNALS = (Signal("u", "x", "Real", "m", (0.3, 0.6, 0.6000000000000001, 0.65, 0.95), (1.5, -2.0, 3.25, 4.0, 0.0, 7.0)),
           Signal("u", "mode", "Integer", None, (0.2, 0.5, 0.9), (0, 3, -7, 12)),
           Signal("v", "on", "Boolean", None, (0.45, 0.7, 0.7), (False, True, False, True)))


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    return build_source(SIGNALS, tmp_path_factory.mktemp("source"))


def test_the_outputs_follow_the_masters_rule_at_every_communication_point(source):
    """Communication points t0 + n h with t0 = 0.3, h = 0.1 (neither a binary fraction): breakpoints on them, an ulp
    off them and between them switch where the master's events would."""
    names = [s.name for s in SIGNALS]
    with FmuUnit(source, "src") as u:
        u.initialize(T0, T0 + 10 * H)
        got, want = [u.get(names)], [[rule(s, T0, H, 0) for s in SIGNALS]]
        for n in range(10):
            u.step(T0 + n * H, H)
            got.append(u.get(names))
            want.append([rule(s, T0, H, n + 1) for s in SIGNALS])
    assert got == want
    assert [row[0] for row in got] == [-2.0, -2.0, -2.0, 4.0, 0.0, 0.0, 0.0, 7.0, 7.0, 7.0, 7.0]
    assert [type(v) for v in got[-1]] == [float, int, bool]


def test_the_schedule_is_the_sources_parameters(source):
    """The parameters override the start values (an SSP parameter set) and are checked: times must not decrease."""
    with FmuUnit(source, "src") as u:
        u.initialize(0.0, 1.0, {"u.x.time[1]": 0.0, "u.x.value[1]": 9.5})
        assert u.get(["u.x"]) == [9.5]
    with FmuUnit(source, "src", logging_on=True) as u:
        with pytest.raises(FMICallException, match=r"fmi2ExitInitializationMode failed"):
            u.initialize(0.0, 1.0, {"u.x.time[3]": 0.1})
        assert re.search(r"u\.x\.time\[3\] = 0\.10000000000000001 is before u\.x\.time\[2\] = 0\.59999999999999998: "
                         r"the times must not decrease", u.errors()[-1]), u.errors()


def test_a_changed_step_is_discarded_with_the_reason(source):
    with FmuUnit(source, "src", logging_on=True) as u:
        u.initialize(0.0, 1.0)
        u.step(0.0, 0.1)
        u.step(0.1, 0.1 * (1 + 1e-12))           # a few ulps (a master counting nanoseconds): the same step
        with pytest.raises(FMICallException, match=r"status 2 \(discard\)"):
            u.step(0.1 + 0.1 * (1 + 1e-12), 0.05)
        assert "the communication step changed from 0.10000000000000001 to 0.050000000000000003" in u.errors()[-1]


def test_fmpy_validates_the_source(source):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(source)) == []


def test_the_fmu_compliance_checker_passes_the_source_without_an_environment(source, tmp_path):
    exe = Path(os.environ.get("FMUCHECK", "/work/hosts/bin/fmuCheck.linux64"))
    if not exe.is_file():
        pytest.skip(f"fmuCheck not built here ({exe}; set FMUCHECK): /work/hosts/README.md")
    res = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(exe), "-h", "0.1", "-s", "1.0", "-l", "3", "-t",
                          str(tmp_path), "-o", str(tmp_path / "out.csv"), str(source)], capture_output=True,
                         text=True, timeout=120)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log[-3000:]
    assert not re.search(r"\[(ERROR|FATAL)\]|FMU status:(Error|Fatal)|^\s*[1-9]\d* Error\(s\)", log, re.M), log
    # its own time sums the steps (0.30000000000000004, ...): the source counts them, as the master's rule does
    rows = [line.split(",") for line in (tmp_path / "out.csv").read_text().splitlines()[1:]]
    assert len(rows) >= 11
    for n, row in enumerate(rows):
        assert [float(row[1]), int(row[2]), bool(int(row[3]))] == [rule(s, 0.0, 0.1, n) for s in SIGNALS], row


def test_a_scenario_without_events_on_inputs_has_no_source(fmus, tmp_path):
    sc = replace(build_scenario("exp2", overrides={"t_end": 0.1}), events=((0.05, "plant", "m_load", 1.0),))
    path = export_ssp(sc, tmp_path / "p.ssp", fmus)
    assert read_events(path) == [(0.05, "plant", "m_load", 1.0)]
    with zipfile.ZipFile(path) as z:
        assert not [n for n in z.namelist() if "EventSource" in n]


@pytest.mark.slow
def test_the_fault_table_holds_for_the_source(source, tmp_path):
    """Every case of ``tests/fault_runner.py`` on the source (another FMU beside it for the foreign GUID, resources
    and FMU state): each call's status is the standard's, nothing refused changes anything, no instance dies."""
    import shutil

    import fault_runner as fr
    from fmpy import read_model_description

    from arm_app import build_c

    other = build_c.ensure_built(names=["TaskTrajectory"])["TaskTrajectory"]
    for f in (source, other):
        shutil.copy(f, tmp_path / f.name)
    fmus = {p.stem: p for p in sorted(tmp_path.glob("*.fmu"))}
    ids = [c.id for c in fr.all_cases({n: read_model_description(str(p)) for n, p in fmus.items()})
           if c.id.startswith(source.stem + "|")]
    results = fr.supervise(ids, tmp_path, jobs=2)
    assert {r.case for r in results} == set(ids) and len(ids) == 1555
    assert [f"{r.case} ({r.kind}): {r.detail}" for r in results if r.outcome == "failed"] == []
    assert {r.outcome for r in results} == {"refused", "accepted"}
