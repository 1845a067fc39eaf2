"""The C glue (``fmu_common/c/fmi2Functions.c``) against hostile raw FMI calls: every case answers the status
the FMI 2.0 standard prescribes, a refusal is logged (status, category, a message naming the call and the
values), and no case kills the process (the cases run in a subprocess, ``tests/c_glue_runner.py``)."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from arm_app import build_c

from conftest import runner_results

ROOT = Path(__file__).resolve().parents[1]
OK, DISCARD, ERROR = 0, 2, 3
INSTANCE, NULL = "instance", "null"
# case -> (the status the standard prescribes, a text the logged reason holds; None: nothing logged at Warning+)
EXPECTED = {
    "uri_file_slash": (INSTANCE, None), "uri_file_3slash": (INSTANCE, None), "uri_localhost": (INSTANCE, None),
    "uri_percent_encoded": (INSTANCE, None), "uri_trailing_slash": (INSTANCE, None),
    "uri_http": (NULL, 'the scheme "http" is not supported'), "uri_empty": (NULL, "fmuResourceLocation is empty"),
    "uri_null": (NULL, "fmuResourceLocation is NULL"), "uri_missing_dir": (NULL, "resources/nope does not exist"),
    "uri_relative": (NULL, "not absolute"), "uri_other_host": (NULL, 'the host "elsewhere" is not this machine'),
    "uri_bad_percent": (NULL, "malformed percent-encoding"), "uri_plain_path": (NULL, "it is not a URI"),
    "uri_other_fmu": (NULL, "is not the resources directory of ArmPlant"),
    "guid_wrong": (NULL, 'wrong GUID "{00000000-0000-0000-0000-000000000000}"'),
    "guid_null": (NULL, "wrong GUID"), "model_exchange": (NULL, "fmi2ModelExchange (0) is not supported"),
    "fmu_type_unknown": (NULL, "fmuType unknown is not supported"),
    "name_null": (NULL, "instanceName is NULL"), "name_empty": (NULL, "instanceName is empty"),
    "name_blank": (NULL, "instanceName is white space only"),
    "callbacks_null": (NULL, None),           # no logger to say why: refused without a message
    "logger_null": (INSTANCE, None),          # runs; its messages go nowhere
    "null_component": (ERROR, None),
    "dostep_instantiated": (ERROR, "fmi2DoStep: not allowed in state instantiated"),
    "getreal_instantiated": (ERROR, "fmi2GetReal: not allowed in state instantiated"),
    "exit_init_instantiated": (ERROR, "fmi2ExitInitializationMode: not allowed in state instantiated"),
    "setup_in_step_mode": (ERROR, "fmi2SetupExperiment: not allowed in state step complete"),
    "enter_init_in_step_mode": (ERROR, "fmi2EnterInitializationMode: not allowed in state step complete"),
    "terminate_twice": (ERROR, "fmi2Terminate: not allowed in state terminated"),
    "dostep_terminated": (ERROR, "fmi2DoStep: not allowed in state terminated"),
    "cancel_step": (ERROR, "fmi2CancelStep: no step is in progress"),
    "set_output": (ERROR, "q[1] (value reference 46, output, continuous) is an output"),
    "set_output_instantiated": (ERROR, "p[1] (value reference 52, output, continuous) is an output"),
    "set_fixed_parameter_in_step_mode": (ERROR, "m2 (value reference 2, parameter, fixed) is a fixed parameter"),
    "set_input_in_step_mode": (OK, None),
    "set_input_terminated": (ERROR, "fmi2SetReal: not allowed in state terminated"),
    "set_at_inclusive_min": (OK, None), "set_friction_zero": (OK, None),
    "set_at_exclusive_min": (ERROR, "m2 = 0 is below its minimum (exclusive) 0"),
    "set_tau_max_zero": (ERROR, "tau_max[1] = 0 is below its minimum (exclusive) 0"),
    "set_below_min": (ERROR, "m_load = -1 is below its minimum 0"),
    "set_nan": (ERROR, "tau[1] = nan is not finite"), "set_inf": (ERROR, "I1 = inf is not finite"),
    "set_integer_at_max": (OK, None),
    "set_integer_above_max": (ERROR, "substeps = 1001 is outside its range [1, 1000]"),
    "set_integer_below_min": (ERROR, "substeps = 0 is outside its range [1, 1000]"),
    "set_unknown_vr": (ERROR, "value reference 99999 (vr[0]) is not a variable of ArmPlant"),
    "get_unknown_vr": (ERROR, "value reference 99999 (vr[0]) is not a variable of ArmPlant"),
    "set_wrong_type": (ERROR, "m2 (value reference 2) is a Real variable, not an Integer"),
    "get_wrong_type": (ERROR, "q[1] (value reference 46) is a Real variable, not a String"),
    "set_selection_out_of_range": (ERROR, "load_model = 3 is outside its range [1, 2]"),
    "set_selection": (OK, None),
    "set_selection_as_string": (ERROR, "is an Integer variable, not a String"),
    "set_null_vr": (ERROR, "vr is NULL with nvr = 1"), "get_null_value": (ERROR, "value is NULL with nvr = 1"),
    "set_nothing_null": (OK, None),
    "set_mixed_refused_whole": (ERROR, "m2 = -1 is below its minimum (exclusive) 0 (value reference 2, vr[1])"),
    "dostep_wrong_time": (ERROR, "currentCommunicationPoint = 0.5, but inst is at time 0"),
    "dostep_time_within_tolerance": (OK, None),
    "dostep_zero_size": (ERROR, "communicationStepSize = 0 must be > 0"),
    "dostep_negative_size": (ERROR, "communicationStepSize = -0.001 must be > 0"),
    "dostep_nan_size": (ERROR, "communicationStepSize = nan must be > 0"),
    "debug_logging_unknown": (ERROR, 'unknown log category "logNope"'), "debug_logging_known": (OK, None),
    "debug_logging_null_categories": (ERROR, "categories is NULL with nCategories = 2"),
    "dostep_past_stop_time": (ERROR, "goes past the stop time 0.01"), "status_queries": (OK, None),
    "exit_init_invalid_parameters": (ERROR, "lc2 must lie on the link, in [0, l2 = 0.80000000000000004] m, got "
                                            "0.90000000000000002; still in initialization mode"),
    "dostep_discard": (DISCARD, "plant state diverged"),
    "state_too_short_buffer": (ERROR, "the buffer has 675 bytes, the state needs 676"),
    "state_corrupted": (ERROR, "does not match its checksum (corrupted)"),
    "state_truncated": (ERROR, "truncated or padded"), "state_wrong_magic": (ERROR, 'no magic "FMUSTATE"'),
    "state_wrong_version": (ERROR, "state format version 99, this FMU reads version 1"),
    "state_foreign_guid": (ERROR, "the state belongs to ArmPlant (GUID"),
    "state_invalid_content": (ERROR, "the state is not valid for inst: I1 = nan is not finite"),
    "state_garbage_pointer": (ERROR, "is not an FMU state of inst"),
    # step canceled (4): the glue never enters it (no asynchronous step), so no FMU state is ever taken in it
    "state_never_taken_machine_state": (ERROR, "state machine state 4 is not a state an FMU state is taken in"),
    "state_free_nulls": (OK, None), "state_reuse": (OK, None), "state_deserialize_reuse": (OK, None),
    "state_roundtrip": (OK, None),
}


@pytest.fixture(scope="module")
def glue_results(fmus, tmp_path_factory):
    c_fmu = build_c.ensure_built()["ArmPlant"]
    d = tmp_path_factory.mktemp("c_glue")
    with zipfile.ZipFile(c_fmu) as z:
        z.extractall(d / "c")
    with zipfile.ZipFile(fmus["ArmPlant"]) as z:       # another FMU's resources
        z.extractall(d / "py")
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "c_glue_runner.py"), str(d / "c"),
                           str(d / "py" / "resources")], capture_output=True, text=True, timeout=300, cwd=ROOT)
    results, started = runner_results(proc.stdout)
    return {"results": results, "started": started, "proc": proc,
            "guid": zipfile.ZipFile(c_fmu).read("modelDescription.xml").decode().split('guid="')[1].split('"')[0]}


def test_the_runner_ran_every_expected_case_and_exited(glue_results):
    proc = glue_results["proc"]
    assert proc.returncode == 0, f"died in case {glue_results['started'][-1:]}: {proc.stderr[-2000:]}"
    assert sorted(glue_results["results"]) == sorted(EXPECTED)


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_a_hostile_call_gets_the_standard_status_and_a_logged_reason(glue_results, case):
    r = glue_results["results"].get(case)
    assert r is not None, f"the process died before {case} finished (last started: {glue_results['started'][-1:]})"
    status, text = EXPECTED[case]
    assert r["status"] == status
    refusals = [(s, cat, msg) for s, cat, msg in r["log"] if s >= 2]
    if text is None:
        assert refusals == []
    else:
        assert any(text in msg for _, _, msg in refusals), refusals
        assert all(cat == {2: "logStatusDiscard", 3: "logStatusError"}[s] for s, cat, _ in refusals)
    if "usable" in r:                              # after a refused call the instance still works
        assert r["usable"] is True


def test_a_wrong_guid_is_refused_with_both_guids(glue_results):
    msg = glue_results["results"]["guid_wrong"]["log"][0][2]
    assert "{00000000-0000-0000-0000-000000000000}" in msg and glue_results["guid"] in msg


def test_the_status_queries_answer_as_the_standard_says(glue_results):
    r = glue_results["results"]["status_queries"]
    # fmi2DoStepStatus after a synchronous step: the status of that step; the time after it; not terminated
    assert (r["statuses"], r["do_step_status"], r["time"], r["terminated"]) == ([OK, OK, OK], OK, 0.001, 0)
    stop = glue_results["results"]["dostep_past_stop_time"]
    assert stop["before"] == [OK] * 10 and stop["last_successful_time"] == 0.01


def test_a_discarded_step_changes_nothing_and_a_restored_state_goes_on(glue_results):
    r = glue_results["results"]["dostep_discard"]
    assert r["last_successful_time"] == [OK, 0.0] and r["terminated"] == [OK, 0] and r["unchanged"] is True
    assert r["dostep_again"] == ERROR           # step failed: only a restored state (or reset) goes on
    assert r["restore"] == [OK, OK, OK]


def test_invalid_parameters_leave_initialization_mode_open(glue_results):
    assert glue_results["results"]["exit_init_invalid_parameters"]["then"] == [OK, OK, OK]


def test_fmu_states_are_freed_reused_and_restored_to_the_bit(glue_results):
    res = glue_results["results"]
    assert res["state_free_nulls"]["nulled"] is True
    assert res["state_reuse"]["same_pointer"] is True
    assert res["state_deserialize_reuse"] == {**res["state_deserialize_reuse"], "same_pointer": True, "restore": OK}
    assert res["state_too_short_buffer"]["untouched"] is True
    assert res["state_invalid_content"]["deserialize"] == OK      # the frame is valid; SetFMUstate checks the content
    assert res["state_roundtrip"]["equal"] is True and res["state_roundtrip"]["time"] == 0.005


def test_the_glue_log_categories_are_those_of_the_model_description(glue_results):
    from fmu_common import cfmu

    text = (cfmu.C_DIR / "glue_common.c").read_text()
    block = text.split("glue_categories[] = {")[1].split("};")[0]
    assert [s.strip().strip('"') for s in block.split(",") if s.strip() != "NULL"] == list(cfmu.CATEGORIES)
