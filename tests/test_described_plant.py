"""The plant of an arm described as data (fmu_plant/arms/planar2.toml) through the paper arm's core, slave class,
FMU build and C model generator: sizes from the description, the pythonfmu and the C FMU equal to a direct RK4 of
ChainModel to 0.0, the FMI validation."""
import math
import shutil
import zipfile

import numpy as np
import pytest

from fmu_common.errors import InvalidInputError, InvalidParameterError
from fmu_common.params import Param, vec
from fmu_plant.chain import ChainModel, load_description
from fmu_plant.parameters import chain_params_type, chain_plant_table
from fmu_plant.plant import ArmPlantCore, capture, rk4_step
from fmu_plant.plant_slave import described_plant, described_unit

H = 1e-3
STEPS = 3000


def torque(t: float) -> tuple:
    """A command that saturates both joints at times (tau_max = 80, 40 N m)."""
    return 30.0 + 70.0 * math.sin(3.0 * t), 45.0 * math.cos(5.0 * t)


def grip(k: int) -> float:
    """The gripper: closed, open from step 1000, closed again (a capture) at step 2000."""
    return 0.0 if 1000 <= k < 2000 else 1.0


def direct(description, steps=STEPS, substeps=1):
    """The plant's outputs per step computed directly from the description's start pose at rest: capture,
    saturation and rk4_step of ChainModel."""
    loaded, empty = ChainModel(description), ChainModel(description).without_payload()
    x, closed = (*description.start, *(0.0,) * loaded.n), 1.0
    out = []
    for k in range(steps):
        x, closed = capture(empty, loaded, x, closed, grip(k))
        x = rk4_step(loaded if closed >= 0.5 else empty, x, loaded.saturate(torque(k * H)), H, substeps)
        p, v = loaded.tip(*x)
        out.append((*x, *p, *v))
    return out


# ---------------------------------------------------------------------- the generic pieces
def test_vectors_of_any_size():
    assert [v.name for v in vec("p", "output", "m", "tip", size=2)] == ["p[1]", "p[2]"]
    assert [v.description for v in vec("p", "output", "m", "tip", size=2, labels=("x", "z"))] == ["tip (x)", "tip (z)"]
    with pytest.raises(TypeError, match="missing 1 required keyword-only argument: 'size'"):
        vec("tau", "input", "N.m", "torque")                          # no default size: the unit's model gives it
    assert Param("length", "m", "l", size=5).fmi_names() == tuple(f"length[{i}]" for i in range(1, 6))
    with pytest.raises(ValueError, match="size must be an integer >= 1, got 0"):
        vec("q", "output", "rad", "angle", size=0)
    with pytest.raises(ValueError, match="size must be an integer >= 1, got 0"):
        Param("q", "rad", "angle", size=0)


def test_the_core_is_sized_by_its_model():
    d = load_description("planar2")
    core = ArmPlantCore(d)
    assert (core.n, core.m, core.x) == (2, 2, (0.0,) * 4)
    out = core.outputs()
    assert (len(out.q), len(out.qd), len(out.p), len(out.v)) == (2, 2, 2, 2)
    with pytest.raises(InvalidParameterError, match=r"q0 must be 2 values \(one per joint\), got 3"):
        ArmPlantCore(d, q0=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match=r"tau must be 2 values \(one per joint\), got 3"):
        core.step((1.0, 2.0, 3.0), H)
    assert len(ArmPlantCore().x) == 6                            # the paper's arm: 3 joints


def test_the_chains_compiled_step_and_tip_are_pythons_to_the_bit():
    from fmu_common.toolchain import find_compiler

    d = load_description("planar2")
    fast, slow = ArmPlantCore(d, substeps=2), ArmPlantCore(d, substeps=2)
    if find_compiler() is None:
        pytest.skip("no C compiler: no compiled step")
    assert fast.kernel is not None and fast.tip_kernel is not None
    slow.kernel = slow.tip_kernel = None                         # the Python path
    for k in range(2000):
        fast.grip(grip(k))
        slow.grip(grip(k))
        fast.step(torque(k * H), H)
        slow.step(torque(k * H), H)
        assert fast.x == slow.x and fast.tip() == slow.tip(), k
    assert ArmPlantCore(d, integrator="solve_ivp").kernel is None


def test_the_chains_capture_conserves_the_momentum():
    d = load_description("planar2")
    loaded = ChainModel(d)
    empty = loaded.without_payload()
    q, qd = (0.3, -1.1), (1.5, -2.0)
    v = loaded.capture_velocities(empty, q, qd)
    np.testing.assert_allclose(loaded.mass_matrix(q) @ v, empty.mass_matrix(q) @ qd, rtol=1e-14, atol=1e-14)
    assert np.abs(np.array(v) - np.array(qd)).max() > 0.01       # the payload slows the arm
    x, closed = capture(empty, loaded, (*q, *qd), 0.0, 1.0)
    assert x == (*q, *v) and closed == 1.0
    assert capture(empty, loaded, (*q, *qd), 1.0, 0.0) == ((*q, *qd), 0.0)     # opening keeps the velocities


def test_the_chains_table_is_generated_from_its_description():
    d = load_description("planar2")
    table = chain_plant_table(d)
    start = table.values()
    assert {k: start[k] for k in ("length[1]", "length[2]", "mass[1]", "mass[2]", "com[2]", "friction[2]",
                                  "tau_max[1]", "tau_max[2]", "g", "m_load", "q0[2]")} == {
        "length[1]": 0.5, "length[2]": 0.5, "mass[1]": 4.0, "mass[2]": 3.0, "com[2]": 0.25, "friction[2]": 0.5,
        "tau_max[1]": 80.0, "tau_max[2]": 40.0, "g": 9.81, "m_load": 1.0, "q0[2]": 1.6}     # q0: [start]
    assert table.config(start).arm.description() == d
    by_name = {v.name: v for v in table.variables()}
    # the bounds are the Link's, Joint's and ChainDescription's fields' (one declaration)
    assert (by_name["mass[2]"].bounds_text(), by_name["com[1]"].bounds_text(), by_name["tau_max[1]"].bounds_text(),
            by_name["g"].bounds_text(), by_name["base_height"].bounds_text()) == (
        "(0, inf]", "[0, inf]", "(0, inf]", "[0, inf]", "-")
    params = chain_params_type(d)
    with pytest.raises(InvalidParameterError, match=r"mass\[2\] must be > 0, got 0.0"):
        params(mass=(4.0, 0.0))
    with pytest.raises(InvalidParameterError,
                       match=r"com\[1\] must lie on the link, in \[0, length\[1\] = 0.5\] m, got 0.6"):
        params(com=(0.6, 0.25))
    with pytest.raises(InvalidParameterError, match="load_model must be one of"):
        params(load_model="both")


def test_the_slave_class_is_sized_by_the_description():
    cls = described_plant("planar2")
    names = [v.name for v in cls.VARIABLES if v.causality != "parameter"]
    assert names == ["tau[1]", "tau[2]", "grip", "q[1]", "q[2]", "qd[1]", "qd[2]", "p[1]", "p[2]", "v[1]", "v[2]"]
    assert [v.description for v in cls.VARIABLES if v.name.startswith("p[")] == [
        "tip position in base x, z (1)", "tip position in base x, z (2)"]
    assert described_unit("planar2").m == 2 and cls.UNIT.n == 2


# ---------------------------------------------------------------------- the FMU
@pytest.fixture(scope="module")
def planar_fmus():
    """The planar arm's plant FMUs: ``{"pythonfmu": path, "C": path}`` (the C one where a compiler is found)."""
    from arm_app import build_c
    from arm_app.build import ensure_built

    out = {"pythonfmu": ensure_built(names=["Planar2Plant"])["Planar2Plant"]}
    c = build_c.ensure_built(names=["Planar2Plant"])
    if "Planar2Plant" in c:
        out["C"] = c["Planar2Plant"]
    return out


@pytest.fixture(params=["pythonfmu", "C"])
def planar_fmu(request, planar_fmus):
    if request.param not in planar_fmus:
        pytest.skip("no C compiler: no C FMU")
    return planar_fmus[request.param]


def _instance(path, tmp_path, start=None):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "unzip")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="planar2")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    for name, value in (start or {}).items():
        fmu.setReal([vr[name]], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vr


def run_fmu(path, tmp_path, steps=STEPS, start=None):
    fmu, vr = _instance(path, tmp_path, start)
    outs = [vr[f"{b}[{i}]"] for b in ("q", "qd", "p", "v") for i in (1, 2)]
    rows = []
    try:
        for k in range(steps):
            fmu.setReal([vr["tau[1]"], vr["tau[2]"], vr["grip"]], [*torque(k * H), grip(k)])
            fmu.doStep(k * H, H)                       # fmpy raises for a status other than OK
            rows.append(tuple(fmu.getReal(outs)))
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(tmp_path / "unzip", ignore_errors=True)
    return rows


def test_the_planar_plant_fmu_is_the_direct_rk4_of_the_chain_to_the_bit(planar_fmu, tmp_path):
    d = load_description("planar2")
    got, want = run_fmu(planar_fmu, tmp_path), direct(d)
    worst = max(abs(a - b) for r, s in zip(got, want) for a, b in zip(r, s))
    assert worst == 0.0
    assert got == want
    assert max(abs(r[2]) for r in got) > 1.0                     # it moves (qd1 rad/s)


def test_the_fmus_parameters_reach_the_core(planar_fmu, tmp_path):
    from dataclasses import replace

    from fmu_plant.chain import Link

    d = load_description("planar2")
    longer = replace(d, links=(d.links[0], Link(0.7, 3.0, 0.25, d.links[1].inertia)))
    got = run_fmu(planar_fmu, tmp_path, 500, {"length[2]": 0.7})
    assert got == direct(longer, 500) and got != direct(d, 500)


def test_the_planar_plant_fmus_validate(planar_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(planar_fmu)) == []


def test_the_planar_plant_fmu_carries_its_description(planar_fmus):
    from arm_app import build

    planar_fmu = planar_fmus["pythonfmu"]
    names = zipfile.ZipFile(planar_fmu).namelist()
    assert "resources/fmu_plant/arms/planar2.toml" in names
    assert zipfile.ZipFile(planar_fmu).read("resources/fmu_plant/arms/planar2.toml") == (
        build.ARMS_DIR / "planar2.toml").read_bytes()
    assert build.ARMS_DIR / "planar2.toml" in build._sources(build.FMUS["Planar2Plant"][1])   # in the digest
    assert "Planar2Plant" in build.available() and build.ARM_FMUS == {"Planar2Plant": "planar2"}


def test_the_planar_plant_fmu_state_round_trips(planar_fmu, tmp_path):
    fmu, vr = _instance(planar_fmu, tmp_path)
    outs = [vr[f"{b}[{i}]"] for b in ("q", "qd") for i in (1, 2)]
    try:
        fmu.setReal([vr["tau[1]"], vr["tau[2]"]], [50.0, -10.0])
        for k in range(100):
            fmu.doStep(k * H, H)
        state = fmu.getFMUState()
        for k in range(100, 200):
            fmu.doStep(k * H, H)
        later = fmu.getReal(outs)
        fmu.setFMUState(state)
        for k in range(100, 200):
            fmu.doStep(k * H, H)
        assert fmu.getReal(outs) == later
        fmu.freeFMUState(state)
    finally:
        fmu.terminate()
        fmu.freeInstance()


SEVERAL = """import json, sys
import fmpy
print(json.dumps([[list(map(float, row)) for row in fmpy.simulate_fmu(p, stop_time=0.05, step_size=1e-3)]
                  for p in sys.argv[1:]]))
"""


def test_several_plant_fmus_in_one_process_each_read_their_own_description(planar_fmus, tmp_path):
    """fmpy extracts, runs and removes each FMU: the described plant after another plant FMU, and twice, reads the
    description its own resources carry (not the folder of the first fmu_plant, removed by then)."""
    import subprocess
    import sys

    from arm_app.build import ensure_built

    arm, planar = str(ensure_built(names=["ArmPlant"])["ArmPlant"]), str(planar_fmus["pythonfmu"])
    res = subprocess.run([sys.executable, "-c", SEVERAL, arm, planar, planar, arm], cwd=tmp_path,
                         env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    import json

    runs = json.loads(res.stdout)
    assert runs[1] == runs[2] and runs[0] == runs[3] and len(runs[1]) == 51
    assert runs[1][-1][1] != 0.0                                  # the arm falls from rest
