"""FMI 3.0 units in the master (:mod:`cosim.fmu3`): the FMI 3.0 C plant in the closed loop with the FMI 2.0
controller and trajectory gives the bits of the all-FMI 2.0 run in both algorithms, through Python, the CLI and
SSP, its array elements connected as ``q[2]`` like the FMI 2.0 scalars; Reference-FMUs' FMI 3.0 FMUs in mixed
systems."""
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from arm_app import build_fmi3
from arm_app.direct import simulate_direct
from cosim.fmu import FmuUnit, read_description
from cosim.fmu3 import Fmu3Unit
from cosim.master import CoSimulation, Connection, System, Unit
from arm_app.scenarios import PAPER_SCENARIOS, build_scenario
from arm_app.systems import export_ssp, scenario_system, simulate_fmus, simulate_ssp

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path("/work/hosts/reference-fmus")


@pytest.fixture(scope="module")
def plant3(fmus):
    return build_fmi3.ensure_built()["ArmPlant"]


def bits(a) -> dict:
    return {n: a[n].view(np.uint64).tolist() for n in a.dtype.names}


def test_the_master_sees_an_fmi3_array_as_its_elements(plant3):
    md = read_description(plant3)
    names = [v.name for v in md.modelVariables]
    assert "time" not in names and "q" not in names
    assert names[names.index("q[1]"):names.index("q[1]") + 3] == ["q[1]", "q[2]", "q[3]"]
    by = {v.name: v for v in md.modelVariables}
    assert (by["q[2]"].type, by["q[2]"].causality, by["q[2]"].unit) == ("Real", "output", "rad")
    assert (by["substeps"].type, by["load_model"].type, by["q0[2]"].start) == ("Integer", "Integer",
                                                                               "0.7843570740407306")
    assert {u.variable.name for u in md.outputs} == {f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)}
    assert all(u.dependencies == [] for u in md.outputs)          # no direct feedthrough, per element


def test_an_fmi3_unit_sets_part_of_an_array_and_reads_elements(plant3):
    unit = FmuUnit(plant3, "plant3")
    try:
        assert isinstance(unit, Fmu3Unit)
        unit.initialize(0.0, 1.0, {"q0[2]": 0.5, "m_load": 2.0, "load_model": 2, "substeps": 2})
        unit.set({"tau[2]": 5.0})
        assert unit.get(["tau[1]", "tau[2]", "tau[3]", "q[2]", "q0[2]", "q0[1]"]) == [0.0, 5.0, 0.0, 0.5, 0.5, 0.0]
        assert unit.get(["load_model", "substeps"]) == [2, 2]          # load_model 2: weight
        unit.step(0.0, 1e-3)
        assert unit.time == 1e-3 and unit.get(["q[2]"])[0] != 0.5
        state = unit.get_state()
        blob = unit.serialize_state(state)
        unit.step(1e-3, 1e-3)
        after = unit.get(["q[1]", "q[2]", "q[3]", "v[3]"])
        unit.set_state(unit.deserialize_state(blob))
        unit.step(1e-3, 1e-3)
        assert unit.get(["q[1]", "q[2]", "q[3]", "v[3]"]) == after
        unit.free_state(state)
    finally:
        unit.close()
    assert unit.errors() == []


def test_a_wrong_element_is_named_by_the_system_check(plant3, fmus):
    sc = build_scenario("exp2")
    system = scenario_system(sc, swap={"plant": plant3})
    bad = System(system.units, (*system.connections[:-1], Connection("plant", "q[4]", "controller", "q[2]")))
    problems = bad.check()
    assert any("no variable 'q[4]' in unit 'plant'" in p for p in problems), problems


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_exp2_with_the_fmi3_plant_equals_the_all_fmi2_run_to_the_bit(plant3, fmus, algorithm):
    sc = build_scenario("exp2")
    ref = simulate_fmus(sc, algorithm)
    system = scenario_system(sc, swap={"plant": plant3})
    assert read_description(system.unit("plant").fmu).fmiVersion == "3.0"
    assert {read_description(u.fmu).fmiVersion for u in system.units if u.name != "plant"} == {"2.0"}
    got = simulate_fmus(sc, algorithm, system=system)
    assert got.dtype.names == ref.dtype.names and len(got) == sc.n_steps + 1
    assert max(float(np.max(np.abs(got[n] - ref[n]))) for n in ref.dtype.names) == 0.0
    assert bits(got) == bits(ref)
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    assert max(np.abs(got[f"plant.p[{i}]"] - direct[f"plant.p[{i}]"]).max() for i in (1, 2, 3)) <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", [s for s in PAPER_SCENARIOS if s != "exp2"])
def test_every_scenario_with_the_fmi3_plant_equals_the_fmi2_run(plant3, fmus, name):
    sc = build_scenario(name)
    for algorithm in ("gauss-seidel", "jacobi"):
        got = simulate_fmus(sc, algorithm, system=scenario_system(sc, swap={"plant": plant3}))
        assert bits(got) == bits(simulate_fmus(sc, algorithm)), (name, algorithm)


def test_the_cli_and_ssp_connect_fmi3_elements_as_fmi2_scalars(plant3, fmus, tmp_path):
    py = [sys.executable, "-m", "cosim"]
    ssp = tmp_path / "mixed.ssp"
    subprocess.run([*py, "export-ssp", "exp2", "--set", f"plant.fmu={plant3}", str(ssp)], cwd=ROOT, check=True,
                   capture_output=True, text=True, timeout=300)
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert 'startElement="plant" startConnector="q[2]" endElement="controller" endConnector="q[2]"' in ssd
    assert zipfile.ZipFile(ssp).read("resources/ArmPlant.fmu") == plant3.read_bytes()
    runs = {"fmi2": ["exp2"], "fmi3": ["exp2", "--set", f"plant.fmu={plant3}"], "ssp": ["--ssp", str(ssp)]}
    out = {}
    for key, extra in runs.items():
        p = subprocess.run([*py, "run", *extra, "--master", "fmpy", "--out", str(tmp_path / key)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        (csv,) = (tmp_path / key).glob("*.csv")          # exp2.csv, or the SSP file's name
        out[key] = csv.read_bytes()
    assert out["fmi2"] == out["fmi3"] == out["ssp"] and len(out["fmi2"]) > 100_000
    sc = build_scenario("exp2")
    assert bits(simulate_ssp(ssp, sc, "jacobi")) == bits(simulate_fmus(sc, "jacobi"))
    assert export_ssp(sc, tmp_path / "again.ssp", swap={"plant": plant3}).exists()


def _reference(version: str, name: str) -> Path:
    path = REFERENCE / version / f"{name}.fmu"
    if not path.exists():
        pytest.skip(f"Reference-FMUs v0.0.39 not built here ({path}; /work/hosts/README.md)")
    return path


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_reference_fmi3_fmus_run_in_the_master_mixed_with_fmi2(algorithm):
    from fmpy import simulate_fmu

    runs = {}
    for d, f in (("2.0", "3.0"), ("3.0", "2.0")):
        system = System((Unit("d", _reference(d, "Dahlquist")),
                         Unit("f", _reference(f, "Feedthrough"), {"Float64_fixed_parameter": 2.5})),
                        (Connection("d", "x", "f", "Float64_continuous_input"),))
        runs[d] = CoSimulation(system, 0.1, algorithm, record=["d.x", "f.Float64_continuous_output"]).run(1.0)
    assert bits(runs["2.0"]) == bits(runs["3.0"])
    x, y = runs["3.0"]["d.x"], runs["3.0"]["f.Float64_continuous_output"]
    assert x[0] == 1.0 and abs(x[-1] - 0.9 ** 10) < 1e-12         # Dahlquist k = 1, forward Euler, h = 0.1
    assert np.array_equal(y, x if algorithm == "gauss-seidel" else np.r_[x[0], x[:-1]])
    alone = CoSimulation(System((Unit("b", _reference("3.0", "BouncingBall")),), ()), 0.01,
                         algorithm, record=["b.h", "b.v"]).run(1.0)
    ref = simulate_fmu(str(_reference("3.0", "BouncingBall")), fmi_type="CoSimulation", output_interval=0.01,
                       stop_time=1.0)
    assert np.array_equal(alone["b.h"], ref["h"]) and np.array_equal(alone["b.v"], ref["v"])


def test_an_fmi3_fmu_with_structural_dimensions_is_refused_with_the_reason():
    from cosim.fmu import FmuLoadError

    with pytest.raises(FmuLoadError, match="'A': an array whose size is a structural parameter"):
        read_description(_reference("3.0", "StateSpace"))

