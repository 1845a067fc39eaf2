"""The FMI 3.0 C ArmPlant (``build/fmus/fmi3/ArmPlant.fmu``, :mod:`arm_app.build_fmi3`): a clean model description
with arrays, units and exact starts; the bits of the FMI 2.0 C and the pythonfmu ArmPlant through FMPy's
FMU3Slave; FMU states that round-trip to the bit; hostile calls refused with fmi3Error and a reason, in a
subprocess that never dies."""
import json
import math
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import pytest
from test_c_fmus import CASES, H, OUTPUTS, Slave, torque

from arm_app import build_c, build_fmi3
from fmu_common import cfmu3
from fmu_plant.parameters import PlantConfig
from fmu_plant.plant_slave import PLANT_VARIABLES

from conftest import runner_results

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("q", "qd", "p", "v")


@pytest.fixture(scope="module")
def fmi3_fmu(fmus):
    return build_fmi3.ensure_built()["ArmPlant"]


class Slave3:
    """One FMPy FMU3Slave instance of an FMI 3.0 FMU, initialised with ``params`` (FMI 2.0 names: ``q0[2]``)."""

    def __init__(self, path: Path, tmp: Path, params: dict, name: str = "inst3"):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=str(tmp / f"fmi3_{path.stem}_{name}"))
        self.var = {v.name: v for v in self.md.modelVariables}
        self.log = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.log.append((status, msg)))
        self.fmu.enterInitializationMode(startTime=0.0)
        arrays: dict = {}
        for k, v in params.items():
            base, _, i = k.partition("[")
            if i:
                arrays.setdefault(base, list(self.get_start(base)))[int(i[:-1]) - 1] = v
            elif isinstance(v, str):
                self.fmu.setString([self.var[k].valueReference], [v])
            elif isinstance(v, int):
                self.fmu.setInt32([self.var[k].valueReference], [v])
            else:
                self.fmu.setFloat64([self.var[k].valueReference], [v])
        for base, values in arrays.items():
            self.fmu.setFloat64([self.var[base].valueReference], values)
        self.fmu.exitInitializationMode()
        self.out = [self.var[n].valueReference for n in ARRAYS]
        self.tau = [self.var["tau"].valueReference]

    def get_start(self, base):
        return [float(x) for x in self.var[base].start.split()]

    def run(self, n0: int, steps: int, scale: float) -> list[list[float]]:
        rows = []
        for n in range(n0, n0 + steps):
            self.fmu.setFloat64(self.tau, torque(n, scale))
            event, terminate, early, last = self.fmu.doStep(n * H, H)
            assert (event, terminate, early) == (False, False, False) and last == (n + 1) * H
            rows.append(self.fmu.getFloat64(self.out, 12))
        return rows

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_fmpy_validates_every_fmi3_fmu_and_its_build_description(fmi3_fmu, name):
    from fmpy.model_description import read_build_description
    from fmpy.validation import validate_fmu

    fmu = build_fmi3.ensure_built(names=[name])[name]
    assert validate_fmu(str(fmu)) == []
    (conf,) = read_build_description(str(fmu))
    names = zipfile.ZipFile(fmu).namelist()
    assert sorted(f for s in conf.sourceFileSets for f in s.sourceFiles) == \
        sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    assert f"binaries/x86_64-linux/{name}.so" in names


def test_vectors_are_arrays_with_units_display_units_and_exact_starts(fmi3_fmu, fmus):
    root = ET.fromstring(zipfile.ZipFile(fmi3_fmu).read("modelDescription.xml"))
    mv = {v.get("name"): v for v in root.find("ModelVariables")}
    (time,) = [v for v in mv.values() if v.get("causality") == "independent"]
    assert (time.tag, time.get("name"), time.get("start")) == ("Float64", "time", None)
    # every x[1..3] of the FMI 2.0 declaration is one array of 3; nothing else is
    bases = {v.name.partition("[")[0] for v in PLANT_VARIABLES if "[" in v.name}
    assert {"q", "qd", "tau", "p", "v", "q0", "qd0", "tau_max", "I2", "I3", "friction", "load_com",
            "load_inertia"} == bases
    for name, v in mv.items():
        dims = [d.get("start") for d in v.findall("Dimension")]
        assert dims == (["3"] if name in bases else []), name
    assert not any("[" in n for n in mv)
    # start values: the declared defaults, to the bit
    py = ET.fromstring(zipfile.ZipFile(fmus["ArmPlant"]).read("modelDescription.xml"))
    for sv in py.find("ModelVariables"):
        start = sv[0].get("start")
        if start is None or sv[0].tag != "Real":
            continue
        base, _, i = sv.get("name").partition("[")
        text = mv[base].get("start").split()[int(i[:-1]) - 1 if i else 0]
        assert float(text).hex() == float(start).hex() and text == repr(float(text)), sv.get("name")
    assert [float(x) for x in mv["q0"].get("start").split()] == list(PlantConfig().q0)
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    assert units["rad"].find("DisplayUnit").attrib == {"name": "deg", "factor": repr(180 / math.pi)}
    assert (mv["q"].get("unit"), mv["q"].get("displayUnit"), mv["tau"].get("unit")) == ("rad", "deg", "N.m")
    assert all(v.get("unit") in units for v in mv.values() if v.get("unit"))
    cs = root.find("CoSimulation")
    assert (cs.get("hasEventMode"), cs.get("providesIntermediateUpdate"), cs.get("canGetAndSetFMUState"),
            cs.get("canSerializeFMUState")) == ("false", "false", "true", "true")
    outputs = {int(o.get("valueReference")) for o in root.find("ModelStructure").findall("Output")}
    assert outputs == {int(mv[n].get("valueReference")) for n in ARRAYS}


def test_array_grouping_refuses_what_cannot_be_an_array():
    from fmu_common import cfmu
    from fmu_common.params import Var

    def cv(name, vr, unit="m"):
        return cfmu.CVar(name, vr, "Real", "input", "continuous", -math.inf, math.inf, False, False, 0.0, None, vr)

    decls = [Var(n, "input", "m", "") for n in ("x[1]", "x[2]", "x[3]", "y[2]", "z[1]", "z[2]", "w")]
    with pytest.raises(cfmu3.FmiArrayError, match=r"y\[2\]: the first element of array 'y'"):
        cfmu3.fmi3_variables([cv("y[2]", 0)], decls, {})
    with pytest.raises(cfmu3.FmiArrayError, match="not consecutive"):
        cfmu3.fmi3_variables([cv("z[1]", 0), cv("w", 1), cv("z[2]", 2)], decls, {})
    other = [*decls[:1], Var("x[2]", "input", "rad", ""), *decls[2:]]
    with pytest.raises(cfmu3.FmiArrayError, match=r"x\[2\] differs from x\[1\]"):
        cfmu3.fmi3_variables([cv("x[1]", 0), cv("x[2]", 1)], other, {})
    got = cfmu3.fmi3_variables([cv("x[1]", 0), cv("x[2]", 1), cv("x[3]", 2), cv("w", 3)], decls, {})
    assert [(v.name, v.vr, v.shape, v.first) for v in got] == [("time", 0, (), -1), ("x", 1, (3,), 0),
                                                               ("w", 2, (), 3)]


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_fmi3_plant_gives_the_bits_of_the_fmi2_c_and_pythonfmu_plants(fmus, fmi3_fmu, tmp_path, case):
    params, scale = CASES[case]
    c3 = Slave3(fmi3_fmu, tmp_path, params)
    c2 = Slave(build_c.ensure_built()["ArmPlant"], tmp_path, params)
    py = Slave(fmus["ArmPlant"], tmp_path, params)
    assert c3.fmu.getFloat64(c3.out, 12) == c2.fmu.getReal(c2.out) == py.fmu.getReal(py.out)
    a, b, c = c3.run(0, 4000, scale), c2.run(0, 4000, scale), py.run(0, 4000, scale)
    assert c3.fmu.getFloat64([0], 1) == [4000 * H]
    for s in (c3, c2, py):
        s.free()
    assert OUTPUTS == [f"{b}[{i}]" for b in ARRAYS for i in (1, 2, 3)]     # the same order of the 12 values
    assert sum(x != y for ra, rb in zip(a, b) for x, y in zip(ra, rb)) == 0
    assert a == b == c                                  # 48,000 values each, ==
    assert max(abs(r[3] - a[0][3]) for r in a) > 0.1    # the arm moved
    assert c3.log == []


def test_fmi3_fmu_states_round_trip_to_the_bit(fmi3_fmu, tmp_path):
    params, scale = CASES["weight_friction_substeps_saturated"]
    s = Slave3(fmi3_fmu, tmp_path, params)
    s.run(0, 1000, scale)
    state = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(state)
    first = s.run(1000, 500, scale)
    s.fmu.setFMUState(state)
    again = s.run(1000, 500, scale)
    restored = s.fmu.deserializeFMUState(blob)
    s.fmu.setFMUState(restored)
    third = s.run(1000, 500, scale)
    s.fmu.freeFMUState(state)
    s.fmu.freeFMUState(restored)
    other = Slave3(fmi3_fmu, tmp_path, {}, name="other")      # other parameters: the state carries them
    theirs = other.fmu.deserializeFMUState(blob)
    other.fmu.setFMUState(theirs)
    fourth = other.run(1000, 500, scale)
    other.fmu.freeFMUState(theirs)
    s.free()
    other.free()
    assert first == again == third == fourth
    assert len(first) == 500 and first[0] != first[-1]


# ------------------------------------------------------------------ hostile calls (tests/fmi3_glue_runner.py)
INSTANCE_REFUSED = {
    "wrong_token": "wrong instantiationToken",
    "empty_name": "instanceName is empty",
    "resource_uri": "not an absolute path (FMI 3.0 passes the native path",
    "resource_missing": "is not a directory",
    "resource_of_another_fmu": "is not the resources directory of ArmPlant",
    "event_mode_used": "has no event mode",
    "intermediate_variables_required": "provides no intermediate update",
    "model_exchange": "co-simulation FMU only",
}
ERRORS = {
    "get_in_instantiated": "fmi3GetFloat64: not allowed in state Instantiated",
    "step_before_initialization": "fmi3DoStep: not allowed in state Instantiated",
    "unknown_value_reference": "value reference 9999 (valueReferences[0]) is not a variable of ArmPlant",
    "wrong_type": "q (value reference 29) is of type Float64, not Int32",
    "a_type_no_variable_has": "is of type Float64, not Float32",
    "n_values_too_small": "nValues = 5, but the 2 variables given hold 6 values",
    "null_values": "values is NULL with nValues = 3",
    "set_output": "is an output: it cannot be set",
    "set_time": "is the independent variable: it cannot be set",
    "set_fixed_parameter_in_step_mode": "a fixed parameter: it can be set only before fmi3ExitInitializationMode",
    "set_nan_input": "tau[2] = nan is not finite",
    "step_wrong_time": "currentCommunicationPoint = 0.5, but inst is at time 0",
    "step_zero_size": "communicationStepSize = 0 must be > 0",
    "step_null_outputs": "the output argument eventHandlingNeeded is NULL",
    "event_mode": "fmi3EnterEventMode: not provided by ArmPlant: it has no event mode",
    "enter_step_mode": "this function leaves Event Mode, which ArmPlant never enters",
    "get_clock": "fmi3GetClock: not provided by ArmPlant: it declares no clocks",
    "update_discrete_states": "fmi3UpdateDiscreteStates: not provided",
    "unknown_log_category": "unknown log category \"logNothing\"",
    "set_foreign_fmu_state": "is not an FMU state of inst",
    "deserialize_corrupted": "does not match its checksum",
    "deserialize_truncated": "truncated or padded",
    "deserialize_garbage": "no magic \"FMU3STAT\"",
    "invalid_parameter_at_exit": "fmi3ExitInitializationMode: invalid parameters of inst: lc2 must lie on the link",
    "step_after_terminate": "fmi3DoStep: not allowed in state Terminated",
    "selection_out_of_range": "load_model = 3 is outside its range [1, 2]",
    "past_stop_time": "goes past the stop time 0.01",
}
QUIET = {"resource_null_is_allowed": "instance", "no_logger_wrong_token": None, "null_instance": 3,
         "step_outputs": 0, "fmu_state_round_trip": 0, "discarded_step_then_restore": 2}


@pytest.fixture(scope="module")
def hostile(fmi3_fmu, fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("fmi3_glue")
    with zipfile.ZipFile(fmi3_fmu) as z:
        z.extractall(d / "c3")
    with zipfile.ZipFile(build_c.ensure_built()["ArmPlant"]) as z:     # the FMI 2.0 C FMU's resources
        z.extractall(d / "c2")
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "fmi3_glue_runner.py"), str(d / "c3"),
                           str(d / "c2" / "resources")], capture_output=True, text=True, timeout=300, cwd=ROOT)
    results, started = runner_results(proc.stdout)
    return {"results": results, "started": started, "proc": proc}


def test_the_fmi3_runner_ran_every_case_and_exited(hostile):
    proc = hostile["proc"]
    assert proc.returncode == 0, f"died in case {hostile['started'][-1:]}: {proc.stderr[-2000:]}"
    assert sorted(hostile["results"]) == sorted({**INSTANCE_REFUSED, **ERRORS, **QUIET})


@pytest.mark.parametrize("case", sorted({**INSTANCE_REFUSED, **ERRORS}))
def test_a_hostile_fmi3_call_gets_fmi3_error_and_a_logged_reason(hostile, case):
    r = hostile["results"][case]
    assert r["status"] == (None if case in INSTANCE_REFUSED else 3)
    errors = [m for s, cat, m in r["log"] if s == 3 and cat == "logStatusError"]
    assert len(errors) == 1 and (INSTANCE_REFUSED.get(case) or ERRORS[case]) in errors[0], r["log"]


def test_the_fmi3_outputs_of_do_step_and_the_allowed_odd_calls(hostile):
    res = hostile["results"]
    assert {c: res[c]["status"] for c in QUIET} == QUIET
    assert res["step_outputs"]["flags"] == [False] * 6 and res["step_outputs"]["last"] == [0.001, 0.002]
    assert res["step_outputs"]["time"] == 0.002
    assert res["fmu_state_round_trip"]["equal"] is True
    assert res["set_nan_input"]["tau"] == [0.0, 0.0, 0.0]                      # nothing set
    d = res["discarded_step_then_restore"]
    assert (d["last"], d["unchanged"], d["step_in_discarded"], d["restored"], d["step_after_restore"]) == \
        (0.0, True, 3, 0, 0)
    assert [s for s, _, _ in d["log"]] == [2] and "the state is that of t = 0" in d["log"][0][2]
    assert "fmi2" not in json.dumps(res)                       # the backend's messages carry the FMI 3.0 names
    bad = res["invalid_parameter_at_exit"]
    assert (bad["set_m2_zero"], bad["exit_after_fix"]) == (3, 0)
    assert res["step_after_terminate"]["after_reset"] == [0, 0, 0]


def test_the_fmi3_binary_exports_only_fmi3_functions(fmi3_fmu, tmp_path):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    with zipfile.ZipFile(fmi3_fmu) as z:
        so = Path(z.extract("binaries/x86_64-linux/ArmPlant.so", tmp_path))
    names = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True,
                           check=True).stdout.split()[2::3]
    header = (Path(fmpy.__file__).parent / "c-code" / "fmi3FunctionTypes.h").read_text()
    declared = {f"fmi3{n}" for n in re.findall(r"\bfmi3(\w+)TYPE\b", header)}
    assert set(names) == declared and len(names) == 75


# ------------------------------------------------------------------ fmusim (Reference-FMUs v0.0.39), no environment
def _fmusim() -> Path:
    import os

    path = Path(os.environ.get("FMUSIM", "/work/hosts/bin/fmusim"))
    if not path.is_file():
        pytest.skip(f"fmusim not built here ({path}; set FMUSIM): /work/hosts/README.md")
    return path


def test_fmusim_runs_the_fmi3_plant_in_a_bare_environment_as_fmpy_does(fmi3_fmu, tmp_path):
    tau = [10.0, 300.0, 50.0]
    fmu = tmp_path / "ArmPlant.fmu"
    shutil.copy(fmi3_fmu, fmu)
    p = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(_fmusim()), "--interface-type", "cs", "--stop-time",
                        "1", "--output-interval", "0.001", "--start-value", "tau", " ".join(map(repr, tau)),
                        "--output-file", str(tmp_path / "arm.csv"), str(fmu)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    lines = (tmp_path / "arm.csv").read_text().splitlines()
    assert lines[0] == '"time","q","qd","p","v"' and len(lines) == 1002
    rows = [[float(x) for col in line.split(",") for x in col.split()] for line in lines[1:]]
    s = Slave3(fmi3_fmu, tmp_path, {f"tau[{i}]": t for i, t in enumerate(tau, 1)})
    ours = [s.fmu.getFloat64(s.out, 12)]
    for n in range(1000):
        s.fmu.doStep(n * H, H)
        ours.append(s.fmu.getFloat64(s.out, 12))
    s.free()
    assert [r[0] for r in rows] == pytest.approx([n * H for n in range(1001)], abs=1e-12)
    worst = max(abs(a - b) / max(1.0, abs(b)) for r, o in zip(rows, ours) for a, b in zip(r[1:], o))
    assert worst <= 1e-12            # fmusim writes 16 significant digits
    assert max(abs(r[2] - rows[0][2]) for r in rows) > 0.1          # the arm moved
