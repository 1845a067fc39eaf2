"""The task-space controller of an arm described as data (fmu_plant/arms/planar2.toml) through the paper arm's slave
class and FMU build: the parameter table generated from the description, the FMU's outputs the core's to the bit, the
payload estimation refused by name, the FMI validation, and the paper arm's controller FMU unchanged."""
import hashlib
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET

import pytest

from fmu_common.errors import InvalidParameterError
from fmu_controller.controller import ControllerConfig, TaskSpaceControllerCore
from fmu_controller.controller_slave import described_controller
from fmu_controller.parameters import described_controller_table
from fmu_plant.chain import load_description

H = 1e-3
STEPS = 1500
ARM = load_description("planar2")
# the paper arm's TaskSpaceController model description (guid and date left out), as main wrote it before the
# described controller: sha256 of arm_app.build.slave_class("TaskSpaceController")(...).to_xml(OPTIONS)
PAPER_MODEL_DESCRIPTION = "54d1ab06ffd8cf7a28c5bb894bbc28a9e30bad4580174b2bf216ab6233fb2b4a"


def inputs(k: int) -> tuple:
    """A sequence of inputs that moves the arm about a regular pose: (q, qd, p_ref, v_ref, a_ref)."""
    t = k * H
    q = (0.4 + 0.3 * math.sin(2.0 * t), 1.3 + 0.4 * math.cos(3.0 * t))
    qd = (0.6 * math.cos(2.0 * t), -1.2 * math.sin(3.0 * t))
    p_ref = (0.55 + 0.05 * math.sin(t), 0.45 + 0.05 * math.cos(2.0 * t))
    v_ref = (0.05 * math.cos(t), -0.1 * math.sin(2.0 * t))
    a_ref = (-0.05 * math.sin(t), -0.2 * math.cos(2.0 * t))
    return q, qd, p_ref, v_ref, a_ref


SETTINGS = {"integral[1]": True, "integral[2]": True, "dx_max[2]": 0.02, "u_max[1]": 2.0, "nominal.mass[2]": 3.3}


def direct(steps=STEPS, mass2=3.3) -> list:
    """The core's (tau, e, u) per step, configured as the FMU by SETTINGS (``mass2``: the nominal link 2's mass)."""
    from dataclasses import replace

    from fmu_plant.chain import Link

    nominal = replace(ARM, links=(ARM.links[0], Link(0.5, mass2, 0.25, ARM.links[1].inertia)))
    core = TaskSpaceControllerCore(ControllerConfig(nominal=nominal, integral=(True, True), dx_max=(0.01, 0.02),
                                                    u_max=(2.0, 1.0)))
    out = []
    for k in range(steps):
        o = core.output(*inputs(k))
        out.append((*o.tau, *o.e, *o.u))
        core.advance(H)
    return out


# ---------------------------------------------------------------------- the table and the class
def test_the_controllers_table_is_generated_from_the_description():
    table = described_controller_table(ARM)
    start = table.values()
    assert {k: start[k] for k in ("dx_max[1]", "dx_max[2]", "tau_max[1]", "tau_max[2]", "integral[2]",
                                  "nominal.length[2]", "nominal.mass[1]", "nominal.m_load", "nominal.g")} == {
        "dx_max[1]": 0.01, "dx_max[2]": 0.01, "tau_max[1]": 80.0, "tau_max[2]": 40.0, "integral[2]": False,
        "nominal.length[2]": 0.5, "nominal.mass[1]": 4.0, "nominal.m_load": 1.0, "nominal.g": 9.81}
    assert not any(n.startswith(("dx_max[3]", "K_I[3]", "nominal.tau_max", "nominal.h0")) for n in start)
    cfg = table.config(start).controller
    assert cfg == ControllerConfig(nominal=ARM) and (cfg.n, cfg.m) == (2, 2)
    by_name = {v.name: v for v in table.variables()}
    assert (by_name["dx_max[2]"].bounds_text(), by_name["tau_max[2]"].bounds_text(),
            by_name["nominal.mass[2]"].bounds_text(), by_name["K_I[1]"].bounds_text()) == (
        "(0, inf]", "(0, inf]", "(0, inf]", "[-inf, 0]")
    with pytest.raises(InvalidParameterError, match=r"^payload_estimation = true needs the paper's arm"):
        table.config({**start, "payload_estimation": True})
    with pytest.raises(InvalidParameterError, match=r"^u_max\[2\] must be > 0, got -1\.0$"):
        table.config({**start, "u_max[2]": -1.0})


def test_the_slave_class_is_sized_by_the_description():
    cls = described_controller("planar2")
    names = [v.name for v in cls.VARIABLES if v.causality != "parameter"]
    assert names == ["q[1]", "q[2]", "qd[1]", "qd[2]", "p_ref[1]", "p_ref[2]", "v_ref[1]", "v_ref[2]", "a_ref[1]",
                     "a_ref[2]", "tau[1]", "tau[2]", "e[1]", "e[2]", "u[1]", "u[2]", "torque_limited"]
    assert [v.description for v in cls.VARIABLES if v.name.startswith("e[")] == [
        "task position error p - p_ref (x)", "task position error p - p_ref (z)"]
    assert described_controller("planar2") is cls


def test_the_paper_arms_controller_model_description_is_unchanged():
    from arm_app import build
    from fmu_common.build_pythonfmu import OPTIONS

    with tempfile.TemporaryDirectory() as d:
        root = build.slave_class("TaskSpaceController")(instance_name="x", resources=d).to_xml(OPTIONS)
    for k in ("guid", "generationDateAndTime"):
        root.attrib.pop(k, None)
    assert hashlib.sha256(ET.tostring(root)).hexdigest() == PAPER_MODEL_DESCRIPTION


# ---------------------------------------------------------------------- the FMU
@pytest.fixture(scope="module")
def controller_fmu():
    from arm_app.build import ensure_built

    return ensure_built(names=["Planar2Controller"])["Planar2Controller"]


def _instance(path, tmp_path, start):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "unzip")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="planar2")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    for name, value in start.items():
        (fmu.setBoolean if isinstance(value, bool) else fmu.setReal)([vr[name]], [value])
    return fmu, vr


def _set_inputs(fmu, vr, k):
    q, qd, p_ref, v_ref, a_ref = inputs(k)
    names = [f"{b}[{i}]" for b in ("q", "qd", "p_ref", "v_ref", "a_ref") for i in (1, 2)]
    fmu.setReal([vr[n] for n in names], [*q, *qd, *p_ref, *v_ref, *a_ref])


def run_fmu(path, tmp_path, steps=STEPS):
    fmu, vr = _instance(path, tmp_path, SETTINGS)
    outs = [vr[f"{b}[{i}]"] for b in ("tau", "e", "u") for i in (1, 2)]
    rows = []
    try:
        _set_inputs(fmu, vr, 0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(steps):
            _set_inputs(fmu, vr, k)
            rows.append(tuple(fmu.getReal(outs)))
            fmu.doStep(k * H, H)                       # fmpy raises for a status other than OK
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(tmp_path / "unzip", ignore_errors=True)
    return rows


def test_the_planar_controller_fmu_is_the_core_to_the_bit(controller_fmu, tmp_path):
    got, want = run_fmu(controller_fmu, tmp_path), direct()
    worst = max(abs(a - b) for r, s in zip(got, want) for a, b in zip(r, s))
    print(f"largest difference FMU - core over {STEPS} steps: {worst}")
    assert worst == 0.0 and got == want
    assert got != direct(mass2=ARM.links[1].mass)                   # the nominal model's parameter reached the core
    assert max(abs(r[0]) for r in got) > 1.0 and len({r[4] for r in got}) > 100     # it computes (tau, u vary)


def test_the_planar_controller_fmu_refuses_payload_estimation_by_name(controller_fmu, tmp_path):
    from ctypes import byref

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation, fmi2True

    md = read_model_description(str(controller_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(controller_fmu), str(tmp_path / "unzip"))
    messages = []
    logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append((status, message)))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = logger
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="planar2")
    fmu.component = fmu.fmi2Instantiate(b"planar2", fmi2CoSimulation, md.guid.encode(),
                                        (tmp_path / "unzip" / "resources").as_uri().encode(), byref(callbacks),
                                        0, fmi2True)
    assert fmu.component is not None
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.setBoolean([vr["payload_estimation"]], [True])
        fmu.enterInitializationMode()
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            fmu.exitInitializationMode()
        assert any(status >= 3 and b"payload_estimation = true needs the paper's arm" in message
                   for status, message in messages), messages
    finally:
        fmu.freeInstance()
        shutil.rmtree(tmp_path / "unzip", ignore_errors=True)


def test_the_planar_controller_fmu_validates(controller_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(controller_fmu)) == []


def test_the_planar_controller_fmu_carries_its_description(controller_fmu):
    import zipfile

    from arm_app import build

    assert zipfile.ZipFile(controller_fmu).read("resources/fmu_plant/arms/planar2.toml") == (
        build.build_c.ARMS_DIR / "planar2.toml").read_bytes()
    assert "Planar2Controller" in build.available()
    assert build.build_c.ARM_CONTROLLER_FMUS == {"Planar2Controller": "planar2"}
    # its C model: the described controllers' declaration and generator, given the arm
    assert build.build_c.C_FMUS["Planar2Controller"] == ("fmu_controller.controller_unit:described_declaration",
                                                         "fmu_controller.cmodel:described_model_c")


def test_the_planar_controller_fmu_runs_at_its_default_inputs(controller_fmu):
    """A host that leaves the inputs at their start values (fmpy.simulate_fmu, fmuCheck) gets a regular pose, the
    reference at its tip: the arm held against gravity, no error."""
    import fmpy

    result = fmpy.simulate_fmu(str(controller_fmu), stop_time=0.01, step_size=1e-3)
    assert all(result[f"e[{i}]"][-1] == 0.0 for i in (1, 2)) and result["tau[1]"][-1] > 1.0
