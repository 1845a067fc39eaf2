"""Fault injection: every FMU x every variable x {NaN, +-Inf, +-1e308, wrong type, unknown reference}
x every FMI state, calls out of sequence, and FMU-state round trips across FMUs and corrupted blobs.

The cases run in subprocesses (``tests/fault_runner.py``), many per process, one group per
FMU and state, two groups at a time: a crash fails the case that was running and the rest of
its group runs again in a fresh process. What each case checks is in the runner's docstring.
"""
from pathlib import Path

import fault_runner as fr
import pytest
from conftest import in_ci
from fmpy import read_model_description

pytestmark = pytest.mark.slow

GROUPS = [(fmu, state) for fmu in ("ArmPlant", "PinocchioArmPlant", "TaskSpaceController", "TaskTrajectory",
                                   "JointPidController") for state in fr.STATES]


@pytest.fixture(scope="module")
def fault_results(fmus):
    mds = {name: read_model_description(str(path)) for name, path in fmus.items()}
    ids = [c.id for c in fr.all_cases(mds)]
    results = fr.supervise(ids, Path(next(iter(fmus.values()))).parent, jobs=2)
    assert len(results) == len(ids)            # every case ran exactly once
    assert {r.case for r in results} == set(ids)
    return results


@pytest.mark.parametrize("fmu, state", GROUPS)
def test_no_fault_kills_the_instance_or_changes_what_it_refused(fmus, fault_results, fmu, state):
    if fmu not in fmus:
        if in_ci():
            pytest.fail(f"{fmu} must be built in CI (its module is a test dependency)")
        pytest.skip(f"{fmu} is not built on this machine")
    mine = [r for r in fault_results if r.case.startswith(f"{fmu}|{state}|")]
    assert len(mine) > 300
    failed = [f"{r.case}: {r.detail}" for r in mine if r.outcome == "failed"]
    assert failed == []
    # both outcomes occur: the matrix holds values that must be refused and values that must be taken
    assert {r.outcome for r in mine} == {"refused", "accepted"}


def test_a_crash_fails_the_running_case_and_the_rest_of_its_group_still_runs(fmus):
    ok = [f"ArmPlant|stepping|getReal|q[{i}]|-" for i in (1, 2, 3)]
    crash = "ArmPlant|stepping|abort|-|-"
    results = fr.supervise([ok[0], crash, ok[1], ok[2]], Path(fmus["ArmPlant"]).parent, jobs=1)
    by_case = {r.case: r for r in results}
    assert [r.case for r in results] == [ok[0], crash, ok[1], ok[2]]
    assert by_case[crash].outcome == "failed" and "the process died" in by_case[crash].detail
    assert all(by_case[c].outcome == "accepted" for c in ok)


def test_a_failed_check_is_a_failed_case_not_a_pass(fmus, monkeypatch):
    """The runner's checks can fail: a case whose expectation is wrong comes back 'failed'."""
    runner = fr.Runner({n: Path(p) for n, p in fmus.items()})
    # setting an input in step mode is legal: claim the FMU should have refused it
    case = fr.Case("ArmPlant", "stepping", "setReal", "tau[1]", "+1e308")
    assert runner.run(case)[0] == "accepted"
    monkeypatch.setattr(fr, "settable", lambda v, state: False)   # a wrong rule: every set must be refused
    with pytest.raises(fr.Failure, match=r"accepted, expected refused"):
        runner.run(case)
