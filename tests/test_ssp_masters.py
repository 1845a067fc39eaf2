"""What other SSP masters need from our files: OMSimulator's annotation, no String and no infinite
parameter; and why FMPy's own ``fmpy.ssp.simulate_ssp`` cannot run the closed loop (docs/cosim.md)."""
import math
import re
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from arm_app.mapping import fmu_parameters
from arm_app.scenarios import SCENARIOS, build_scenario
from cosim.ssp import NS, SSD_NAME, read_experiment
from arm_app.systems import export_ssp, simulate_fmus, simulate_ssp

CASES = [(name, {}) for name in SCENARIOS] + [("exp2", {"controller": "joint-pid"}), ("exp1", {"elbow": "down"})]


def ssd_root(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read(SSD_NAME))


@pytest.mark.parametrize("name, overrides", CASES)
def test_every_export_carries_what_omsimulator_imports(fmus, tmp_path, name, overrides):
    sc = build_scenario(name, overrides={**overrides, "t_end": 0.2})
    path = export_ssp(sc, tmp_path / f"{name}.ssp", fmus)
    root = ssd_root(path)
    system = root.find("ssd:System", NS)
    # OMSimulator takes only identifiers as names ("exp2-integral" is not one: it aborts)
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", root.get("name")) and system.get("name") == root.get("name")
    assert system.get("description") == name
    # a DefaultExperiment without OMSimulator's own annotation is "deprecated content" to it (a warning per run)
    assert root.findall("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/"
                        "oms:Annotations/oms:SimulationInformation", NS)
    masters = system.findall("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                             "oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert [(m.get("description"), float(m.get("stepSize"))) for m in masters] == [("oms-ma", sc.h)]
    assert read_experiment(path) == (0.0, sc.t_end, sc.h)
    parameters = root.findall(".//ssv:Parameter", NS)
    # none left out; a scenario's events on inputs are a signal source's schedule (tests/test_sources.py)
    schedule = {p.get("name") for c in root.iter(f"{{{NS['ssd']}}}Component") if c.get("name") == "events"
                for p in c.iter(f"{{{NS['ssv']}}}Parameter")}
    # plant.grip.value[0], and a time and a value for each event before t_end (a later one is never applied)
    before = [e for e in sc.events if e[0] < sc.t_end]
    assert len(schedule) == (1 + 2 * len(before) if sc.events else 0)
    assert len(parameters) == sum(len(v) for v in fmu_parameters(sc).values()) + len(schedule)
    for p in parameters:
        (value,) = list(p)
        kind = value.tag.split("}")[1]
        assert kind in ("Real", "Integer", "Boolean"), (p.get("name"), kind)      # OMSimulator imports these
        if kind == "Real":
            assert math.isfinite(float(value.get("value"))), p.get("name")
    for connector in root.iter(f"{{{NS['ssd']}}}Connector"):
        assert list(connector)[0].tag.split("}")[1] in ("Real", "Integer", "Boolean")


@pytest.mark.parametrize("name", ["exp1", "exp2-pick-place"])
def test_the_file_runs_as_the_scenario_to_the_bit(fmus, tmp_path, name):
    sc = build_scenario(name, overrides={"t_end": 0.5})
    direct = simulate_fmus(sc)
    again = simulate_ssp(export_ssp(sc, tmp_path / f"{name}.ssp", fmus), sc)
    for column in direct.dtype.names:
        assert np.array_equal(again[column], direct[column]), column


def test_fmpy_simulate_ssp_sets_every_input_to_zero_before_the_first_step(fmus, tmp_path):
    """FMPy's simulate_ssp (fmpy 0.3): every connector is 0.0 when the first doStep is called and the
    inline parameter sets are not applied, so the controller gets q = (0, 0, 0), the singular pose."""
    from fmpy.fmi1 import FMICallException
    from fmpy.ssp.simulation import simulate_ssp as fmpy_simulate_ssp

    sc = build_scenario("exp2", overrides={"t_end": 0.01})
    path = export_ssp(sc, tmp_path / "exp2.ssp", fmus)
    with pytest.raises(FMICallException, match=r"fmi2DoStep failed with status 2 \(discard\)"):
        fmpy_simulate_ssp(str(path), stop_time=sc.t_end, step_size=sc.h)
