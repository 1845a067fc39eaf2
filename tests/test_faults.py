"""Fault injection: every FMU x fmi2Instantiate faults (every form of resource URI, wrong GUID, another FMU's
GUID and resources, ModelExchange) and every variable x {NaN, +-Inf, +-1e308, 0, wrong type, unknown reference}
x every FMI state, calls out of sequence, and FMU-state round trips across FMUs and corrupted blobs; each call's
status against the one table of the FMI 2.0 standard (``fault_runner.EXPECTED``).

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
                                   "JointPidController", "Planar2Plant", "Planar2Controller", "Planar2Trajectory")
          for state in fr.GROUPS]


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
    assert len(mine) >= (len(fr.INSTANTIATE) if state == "instantiate" else 300)
    failed = [f"{r.case} ({r.kind}): {r.detail}" for r in mine if r.outcome == "failed"]
    assert failed == []
    # both outcomes occur: the matrix holds values that must be refused and values that must be taken
    assert {r.outcome for r in mine} == {"refused", "accepted"}


def test_the_expected_statuses_are_the_standards():
    """One table: a legal call answers fmi2OK, every refusal fmi2Error, a refused fmi2Instantiate NULL."""
    assert fr.EXPECTED["legal"] == fr.OK
    assert fr.EXPECTED["instantiation refused"] == fr.NULL
    assert {k for k, v in fr.EXPECTED.items() if v == fr.ERROR} == set(fr.EXPECTED) - {"legal",
                                                                                        "instantiation refused"}
    kinds = set(fr.INSTANTIATE.values()) | set(fr.BLOBS.values()) | set(fr.PYTHON_BLOBS.values())
    assert kinds <= set(fr.EXPECTED)


def test_a_crash_fails_the_running_case_and_the_rest_of_its_group_still_runs(fmus):
    ok = [f"ArmPlant|stepping|getReal|q[{i}]|-" for i in (1, 2, 3)]
    crash = "ArmPlant|stepping|abort|-|-"
    results = fr.supervise([ok[0], crash, ok[1], ok[2]], Path(fmus["ArmPlant"]).parent, jobs=1)
    by_case = {r.case: r for r in results}
    assert [r.case for r in results] == [ok[0], crash, ok[1], ok[2]]
    assert by_case[crash].outcome == "failed" and "the process died" in by_case[crash].detail
    assert all(by_case[c].outcome == "accepted" for c in ok)


def test_a_failed_check_is_a_failed_case_not_a_pass(fmus, monkeypatch):
    """The runner's checks can fail: a case whose expectation is wrong comes back 'failed', of its kind."""
    runner = fr.Runner({n: Path(p) for n, p in fmus.items()})
    # setting an input in step mode is legal: claim the FMU should have refused it
    case = fr.Case("ArmPlant", "stepping", "setReal", "tau[1]", "+1e308")
    assert runner.run(case)[0] == "accepted"
    monkeypatch.setattr(fr, "settable", lambda v, state: False)   # a wrong rule: every set must be refused
    with pytest.raises(fr.Failure, match=r"fmi2SetReal \(not settable now\) was accepted without a message") as info:
        runner.run(case)
    assert info.value.kind == "silent"
    # a refusal with another status than the table's
    monkeypatch.undo()
    monkeypatch.setitem(fr.EXPECTED, "invalid value", fr.DISCARD)
    with pytest.raises(fr.Failure, match=r"returned fmi2Error, expected fmi2Discard") as info:
        runner.run(fr.Case("ArmPlant", "stepping", "setReal", "tau[1]", "nan"))
    assert info.value.kind == "status"


C_GROUPS = [(fmu, state) for fmu in ("ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController",
                                     "Planar2Plant", "Planar2Controller", "Planar2Trajectory")
            for state in fr.GROUPS]


@pytest.fixture(scope="module")
def c_fault_results(fmus):
    """Every case on every C FMU (:data:`arm_app.build_c.C_FMUS`), from their own folder (the cross-FMU cases take
    each other's)."""
    from arm_app import build_c

    built = build_c.ensure_built()
    assert sorted(built) == sorted(build_c.C_FMUS)
    d = Path(next(iter(built.values()))).parent
    mds = {name: read_model_description(str(path)) for name, path in built.items()}
    ids = [c.id for c in fr.all_cases(mds)]
    results = fr.supervise(ids, d, jobs=2)
    assert sorted(r.case for r in results) == sorted(ids)     # every case ran exactly once
    return results


@pytest.mark.parametrize("fmu, state", C_GROUPS)
def test_the_same_table_holds_for_the_c_fmus(c_fault_results, fmu, state):
    """The C units answer from the same glue: the table needs no change."""
    mine = [r for r in c_fault_results if r.case.startswith(f"{fmu}|{state}|")]
    assert len(mine) >= (len(fr.INSTANTIATE) if state == "instantiate" else 300)
    assert [f"{r.case} ({r.kind}): {r.detail}" for r in mine if r.outcome == "failed"] == []
    assert {r.outcome for r in mine} == {"refused", "accepted"}
