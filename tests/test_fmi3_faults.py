"""Fault injection on every FMI 3.0 C FMU (``tests/fmi3_fault_runner.py``, one subprocess per unit): every
variable x {NaN, +-Inf, +-1e308, out-of-range and legal values, the setter of another type, a wrong nValues} x
every state (Instantiated, Initialization Mode, Step Mode, Terminated), and unknown value references.

FMI 3.0 prescribes ``fmi3Error`` for an illegal argument or a call the state does not allow; the glue refuses
exactly what the declarations and the state machine rule out, with a logged reason naming the function, changes
nothing, and the rest of the run gives the bits of a run without the fault. An accepted value reads back as set;
no case returns ``fmi3Fatal`` or kills the process.
"""
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from arm_app import build_c, build_fmi3
from fmu_controller.controller_slave import JOINT_PID_VARIABLES, TASK_SPACE_VARIABLES
from fmu_plant.arm import ArmModel
from fmu_plant.chain import load_description
from fmu_plant.parameters import PlantConfig
from fmu_plant.plant_slave import PLANT_VARIABLES
from fmu_trajectory.trajectory_fmi import TRAJECTORY_VARIABLES

from conftest import runner_results

ROOT = Path(__file__).resolve().parents[1]
STATES = ("instantiated", "initialization", "stepping", "terminated")
FLOAT_VALUES = ("nan", "inf", "-inf", 1e308, -1e308)
_Q0 = list(PlantConfig().q0)
_LAW_INPUTS = {"q": _Q0, "qd": [0.0] * 3, "p_ref": [float(v) for v in ArmModel(PlantConfig().arm).tip_position(_Q0)],
               "v_ref": [0.0] * 3, "a_ref": [0.0] * 3}     # at the start pose, on the reference: every law computes
UNITS = {  # unit -> (its declarations, the inputs set in Initialization Mode)
    "ArmPlant": (PLANT_VARIABLES, {"tau": [10.0, 300.0, 50.0]}),
    "TaskTrajectory": (TRAJECTORY_VARIABLES, {}),
    "TaskSpaceController": (TASK_SPACE_VARIABLES, _LAW_INPUTS),
    "JointPidController": (JOINT_PID_VARIABLES, _LAW_INPUTS),
}
# every described arm's FMUs with a C model (arm_app.build_c.DESCRIBED): the plant pushed, the controller at a
# regular pose of the arm (its inputs' start values: the reference at its tip), the trajectory without inputs
for _name in (n for n in build_c.C_FMUS if n in build_c.DESCRIBED):
    _decl = build_c.declaration(_name)
    _inputs = {"tau": [10.0] * load_description(build_c.DESCRIBED[_name].arm).n} if _name in build_c.ARM_FMUS else {}
    UNITS[_name] = (_decl.variables, _inputs)


def _variables(fmu: Path) -> list[dict]:
    md = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    out = []
    for v in md.find("ModelVariables"):
        n = 1
        for d in v.findall("Dimension"):
            n *= int(d.get("start"))
        out.append({"name": v.get("name"), "vr": int(v.get("valueReference")), "type": v.tag, "n": n,
                    "causality": v.get("causality"), "variability": v.get("variability")})
    return out


def _legal(decl, value) -> bool:
    """Whether the declaration admits ``value`` (the C glue's rules: finite unless allow_inf, the bounds,
    an exclusive minimum; a selection is an Integer within its bounds)."""
    if decl.kind in (str, bool):
        return True
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not decl.allow_inf):
        return False
    if decl.min is not None and (x < decl.min or (decl.min_exclusive and x == decl.min)):
        return False
    return decl.max is None or x <= decl.max


def _settable(v, state) -> bool:
    if state == "terminated" or v["causality"] not in ("parameter", "input"):
        return False
    return state != "stepping" or v["causality"] == "input" or v["variability"] == "tunable"


def cases(fmu: Path, declarations) -> list[dict]:
    decls = {v.name: v for v in declarations}
    out = [{"id": "clean", "var": "?", "vr": 0, "setter": "Float64", "element": 0, "value": 0.0, "state": "none",
            "refused": False}]
    for v in _variables(fmu):
        element = 1 if v["n"] > 1 else 0
        decl = decls.get(f"{v['name']}[{element + 1}]" if v["n"] > 1 else v["name"])
        own = v["type"]
        values = {"Float64": FLOAT_VALUES, "Int32": (0, 1001, 2**31 - 1, 5), "Boolean": (False, True),
                  "String": ("feather", "", "weight")}[own]
        for state in STATES:
            trials = [(own, x, 0) for x in values]
            trials.append(("Int32" if own != "Int32" else "Float64", 1, 0))       # the setter of another type
            trials.append((own, values[-1], -1 if v["n"] > 1 else 1))             # a wrong nValues
            for setter, value, extra in trials:
                if decl is None:                                                   # time: never settable
                    refused = True
                else:
                    refused = (setter != own or extra != 0 or not _settable(v, state)
                               or not _legal(decl, value))
                out.append({"id": f"{v['name']}|{state}|{setter}|{value}|{extra}", "var": v["name"], "vr": v["vr"],
                            "setter": setter, "element": element, "value": value, "extra_values": extra,
                            "state": state, "refused": refused})
    for state in STATES:
        out.append({"id": f"unknown|{state}", "var": "?", "vr": 9999, "setter": "Float64", "element": 0,
                    "value": 1.0, "state": state, "refused": True})
    return out


@pytest.fixture(scope="module", params=sorted(UNITS))
def fault_results(fmus, tmp_path_factory, request):
    declarations, inputs = UNITS[request.param]
    fmu = build_fmi3.ensure_built()[request.param]
    d = tmp_path_factory.mktemp("fmi3_faults")
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    all_cases = cases(fmu, declarations)
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "fmi3_fault_runner.py"), str(d), json.dumps(inputs)],
                          input="\n".join(json.dumps(c) for c in all_cases), capture_output=True, text=True,
                          timeout=600, cwd=ROOT)
    results, started = runner_results(proc.stdout)
    return {c["id"]: c for c in all_cases}, results, proc, started


def test_every_fault_case_ran_and_the_process_lived(fault_results):
    cases_, results, proc, started = fault_results
    assert proc.returncode == 0, f"died in case {started[-1:]}: {proc.stderr[-2000:]}"
    assert set(results) == set(cases_) and len(results) > 200
    assert all(r["freed"] for r in results.values())


def test_a_fault_is_refused_with_fmi3_error_exactly_when_the_rules_say(fault_results):
    cases_, results, _, _ = fault_results
    wrong = {k: (c["refused"], results[k].get("status")) for k, c in cases_.items()
             if c["state"] != "none" and (results[k]["status"] == 3) != c["refused"]}
    assert wrong == {}
    assert all(r.get("status", 0) in (0, 3) for r in results.values())          # OK or fmi3Error, nothing else
    assert not any(4 in r["sequence"] for r in results.values())                  # never fmi3Fatal
    refused = [k for k, c in cases_.items() if c["refused"]]
    accepted = [k for k, c in cases_.items() if not c["refused"] and c["state"] != "none"]
    assert len(refused) > 150 and len(accepted) > 20


def test_a_refused_fault_logs_why_changes_nothing_and_the_run_goes_on_to_the_same_bits(fault_results):
    cases_, results, _, _ = fault_results
    clean = results["clean"]
    assert clean["sequence"] == [0] * 6 and clean["final"] is not None
    bad = {}
    for k, c in cases_.items():
        if not c["refused"]:
            continue
        r = results[k]
        errors = [m for s, cat, m in r["log"] if s == 3 and cat == "logStatusError"]
        setter = "fmi3Set" + c["setter"]
        if not (len(errors) == 1 and errors[0].startswith(setter + ":")):
            bad[k] = f"log {r['log']}"
        elif r["unchanged"] is False:
            bad[k] = "a refused call changed a value"
        elif r["sequence"] != [0] * 6 or r["final"] != clean["final"]:
            bad[k] = f"the run after the refusal differs: {r['sequence']}"
    assert bad == {}


def test_an_accepted_value_reads_back_as_set(fault_results):
    cases_, results, _, _ = fault_results
    bad = {}
    for k, c in cases_.items():
        if c["refused"] or c["state"] in ("none", "instantiated"):
            continue
        got = results[k]["read_back"][c["element"]]
        want = float(c["value"]).hex() if c["setter"] == "Float64" else c["value"]
        if got != want:
            bad[k] = (got, want)
    assert bad == {}
