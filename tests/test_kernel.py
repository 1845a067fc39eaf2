"""The compiled RK4 step and tip kinematics (fmu_plant.kernel) are Python's to the bit, follow the Python
equations, and their absence (or failure) leaves the plant on the Python path, never raising."""
import math
import os
import pickle
import random
import subprocess
import sys
import zipfile
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import fmu_common.codegen as codegen
import fmu_plant.kernel as kernel
from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_common.toolchain import find_compiler
from fmu_plant.arm import ArmModel, ArmParams
from fmu_common.codegen import Loaded, Trace, TracingError, load, operand
from fmu_plant.kernel import rk4_source, tip_source
from fmu_plant.plant import ArmPlantCore, rk4_step

from conftest import ROOT, in_ci


@pytest.fixture(scope="module")
def compiler():
    cc = find_compiler()
    if cc is None:
        if in_ci():
            pytest.fail("CI needs a C compiler for the compiled RK4 step")
        pytest.skip("no C compiler: the plant runs the Python path only")
    return cc


@pytest.fixture(scope="module")
def step(compiler):
    loaded = kernel.compiled_step()
    assert loaded.function is not None, loaded.origin
    return loaded.function


@pytest.fixture(scope="module")
def tip(compiler):
    loaded = kernel.compiled_tip()
    assert loaded.function is not None, loaded.origin
    return loaded.function


def disable_kernels(monkeypatch) -> None:
    """Plant cores built from now on have no compiled step and no compiled tip (the Python path)."""
    for name in ("compiled_step", "compiled_tip"):
        monkeypatch.setattr(kernel, name, lambda kernels=None: Loaded(None, "disabled by the test"))


@pytest.fixture
def python_only(monkeypatch):
    """Plant cores built while this is active have no kernels (the Python path)."""
    disable_kernels(monkeypatch)


def hexes(values) -> list[str]:
    """The floats of ``values`` (nested tuples) as :meth:`float.hex`: equal strings are equal bits (the sign
    of a zero included), and a nested result's shape must match too."""
    return [hexes(v) if isinstance(v, tuple) else float.hex(v) for v in values]


def random_arm(r: random.Random) -> ArmParams:
    link, ia = r.uniform(0.4, 1.2), r.uniform(0.0, 0.05)
    return ArmParams(I1=r.uniform(0.5, 5.0), m2=r.uniform(5.0, 40.0), m3=r.uniform(5.0, 40.0), l2=link,
                     l3=r.uniform(0.4, 1.2), lc2=r.uniform(0.1, 0.9) * link,
                     I2=(ia, 0.4, 0.4 + r.uniform(0.0, 1.0) * ia),
                     friction=tuple(r.uniform(0.0, 8.0) for _ in range(3)), g=r.choice([9.81, 1.62, 0.0]),
                     m_load=r.uniform(0.0, 30.0), load_model=r.choice(["mass", "weight"]))


def random_case(r: random.Random):
    x = tuple(r.uniform(-math.pi, math.pi) for _ in range(3)) + tuple(r.uniform(-8.0, 8.0) for _ in range(3))
    tau = tuple(r.uniform(-600.0, 600.0) for _ in range(3))
    return x, tau, r.choice([1e-4, 1e-3, 2.5e-3, 0.01, 0.05]), r.randint(1, 5)


def test_the_kernel_is_the_python_rk4_step_to_the_bit(step):
    r = random.Random(10)
    cases = 0
    for _ in range(300):
        model = ArmModel(random_arm(r))
        for _ in range(20):
            x, tau, dt, n = random_case(r)
            want = rk4_step(model, x, tau, dt, n)
            got = step(x, tau, dt, n, model.inertial, model.friction)
            assert got == want, (model.params, x, tau, dt, n)
            assert all(type(v) is float for v in got)
            cases += 1
    assert cases == 6000


def test_the_plant_core_uses_the_kernel_and_equals_the_python_path_over_a_run(step, monkeypatch):
    r = random.Random(11)
    params = random_arm(r)
    fast = ArmPlantCore(params, q0=(0.1, 0.6, -1.2), qd0=(0.5, -0.2, 0.3), substeps=3)
    assert fast.kernel is step
    monkeypatch.setattr(kernel, "compiled_step", lambda kernels=None: Loaded(None, "disabled by the test"))
    slow = ArmPlantCore(params, q0=(0.1, 0.6, -1.2), qd0=(0.5, -0.2, 0.3), substeps=3)
    assert slow.kernel is None
    for n in range(2000):
        tau = tuple(r.uniform(-700.0, 700.0) for _ in range(3))       # saturates now and then
        fast.step(tau, 1e-3)
        slow.step(tau, 1e-3)
        assert fast.x == slow.x, n


@pytest.mark.parametrize("scenario", ["exp1", "exp2", "exp2-integral"])
def test_direct_simulation_is_unchanged_to_the_bit(step, tip, monkeypatch, scenario):
    sc = build_scenario(scenario, "mass")
    core = ArmPlantCore(sc.plant, integrator=sc.integrator, substeps=sc.substeps)
    assert core.kernel is step and core.tip_kernel is tip
    compiled = simulate_direct(sc)
    disable_kernels(monkeypatch)
    core = ArmPlantCore(sc.plant)
    assert core.kernel is None and core.tip_kernel is None
    python = simulate_direct(sc)
    assert compiled.dtype == python.dtype
    for name in python.dtype.names:
        assert np.array_equal(compiled[name], python[name]), name


def test_changed_coefficients_change_the_kernel_as_they_change_python(step):
    """The coefficients are inputs: a model whose packed coefficients differ gives another result, Python's."""
    model = ArmModel()
    x, tau = (0.2, 0.7, -1.1, 0.4, -0.3, 0.9), (40.0, 250.0, 60.0)
    before = step(x, tau, 1e-3, 2, model.inertial, model.friction)
    for i in range(len(model.inertial)):
        changed = ArmModel()
        # (the coefficients of a payload's centre of mass off the link's axis are 0 here: set them)
        changed.inertial = tuple((c * 1.25 or 0.1) if j == i else c for j, c in enumerate(model.inertial))
        got = step(x, tau, 1e-3, 2, changed.inertial, changed.friction)
        assert got == rk4_step(changed, x, tau, 1e-3, 2)
        assert got != before, i
    changed = ArmModel(ArmParams(friction=(1.0, 2.0, 3.0)))
    assert step(x, tau, 1e-3, 2, changed.inertial, changed.friction) == rk4_step(changed, x, tau, 1e-3, 2) != before


def test_a_plant_core_follows_its_model_when_its_coefficients_change(step):
    core = ArmPlantCore(q0=(0.0, 0.5, -1.0))
    core.step((0.0, 100.0, 0.0), 1e-3)
    model = core.dynamics
    model.inertial = (*model.inertial[:6], 2.0 * model.inertial[6], *model.inertial[7:])   # G3 doubled
    x = core.x
    core.step((0.0, 100.0, 0.0), 1e-3)
    assert core.kernel is step
    assert core.x == rk4_step(model, x, (0.0, 100.0, 0.0), 1e-3)
    assert core.x != rk4_step(ArmModel(), x, (0.0, 100.0, 0.0), 1e-3)


class StiffGravity(ArmModel):
    """Another equation: the elbow's gravity torque scaled by 1.5 (as if the Python were edited)."""

    def dynamics_terms(self, q2, q3, w1, w2, w3, S=None):
        m11, m22, m23, m33, h1, h2, h3, g2, g3 = super().dynamics_terms(q2, q3, w1, w2, w3, S)
        return m11, m22, m23, m33, h1, h2, h3, g2 - 0.5 * g3, 1.5 * g3


def edited_kernel(source, edited: type, cache, compiler):
    """The function ``source`` generates from ``edited`` (an ArmModel whose Python multiplies a term by 1.5),
    compiled into ``cache``, after checking that its module is another than ArmModel's and holds the 1.5."""
    plain, changed = source(ArmModel), source(edited)
    assert plain.name != changed.name
    assert "0x1.8000000000000p+0" in changed.text and "0x1.8000000000000p+0" not in plain.text
    loaded = load(source, edited, shipped=None, cache=cache, compiler=compiler)
    assert loaded.function is not None, loaded.origin
    assert loaded.origin.startswith(str(cache / changed.name))
    return loaded.function


def test_the_kernel_is_generated_from_the_python_equations(compiler, tmp_path):
    """Edit the Python equation: the generated module changes and equals the edited Python to the bit."""
    step = edited_kernel(rk4_source, StiffGravity, tmp_path, compiler)
    r = random.Random(12)
    for _ in range(200):
        model = StiffGravity(random_arm(r).with_updates(g=9.81))      # with gravity, to change
        x, tau, dt, n = random_case(r)
        got = step(x, tau, dt, n, model.inertial, model.friction)
        assert got == rk4_step(model, x, tau, dt, n)
        ref = ArmModel(model.params)
        assert got != rk4_step(ref, x, tau, dt, n)
    # a plant core integrating the edited model is not a plain ArmModel: it stays on the Python path
    assert ArmPlantCore(dynamics=StiffGravity()).kernel is None


def test_the_cache_is_reused_and_keyed_by_the_source(compiler, tmp_path):
    first = load(rk4_source, shipped=None, cache=tmp_path, compiler=compiler)
    stamp = os.stat(first.origin).st_mtime_ns
    again = load(rk4_source, shipped=None, cache=tmp_path, compiler=compiler)
    assert again.origin == first.origin and os.stat(again.origin).st_mtime_ns == stamp
    name = rk4_source().name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"{name}.c", os.path.basename(first.origin)])
    assert (tmp_path / f"{name}.c").read_text() == rk4_source().text


def test_generated_c_holds_python_constants_exactly():
    trace = Trace()
    a = trace.input("a")
    y = (-0.5 * a + 0.1) / 3 - (1.0 / 3.0) * -a
    assert trace.lines == ["const double v0 = (-0x1.0000000000000p-1) * a;",
                           "const double v1 = v0 + 0x1.999999999999ap-4;",
                           "const double v2 = v1 / 0x1.8000000000000p+1;",
                           "const double v3 = -a;",
                           "const double v4 = 0x1.5555555555555p-2 * v3;",
                           "const double v5 = v2 - v4;"]
    assert y.ref == "v5"
    assert float.fromhex(operand(0.1)) == 0.1
    assert operand("0.1") is None and operand(2 ** 60) is None


@pytest.mark.parametrize("code, match", [
    (lambda a: a if a else 0.0, "truth test"),
    (lambda a: 1.0 if a == 1.0 else 0.0, "truth test on the traced Boolean b0"),
    (lambda a: a < 1.0 and a > 0.0, "truth test on the traced Boolean b0"),
    (lambda a: 1.0 + float("inf") * a, "no literal"),
])
def test_the_tracer_refuses_what_straight_line_c_cannot_hold(code, match):
    with pytest.raises(TracingError, match=match):
        code(Trace().input("a"))


class Branching(ArmModel):
    def joint_acceleration(self, q1, q2, q3, w1, w2, w3, t1, t2, t3, S=None):
        a = super().joint_acceleration(q1, q2, q3, w1, w2, w3, t1, t2, t3, S)
        return a if w1 > 0.0 else (0.0, 0.0, 0.0)


def test_untraceable_dynamics_give_no_kernel_and_say_why(tmp_path, compiler):
    with pytest.raises(TracingError, match="tracing Branching's RK4 step failed"):
        rk4_source(Branching)
    loaded = load(rk4_source, Branching, shipped=None, cache=tmp_path, compiler=compiler)
    assert loaded.function is None and "tracing Branching's RK4 step failed" in loaded.origin
    assert list(tmp_path.iterdir()) == []


def test_no_compiler_no_cache_broken_compiler_or_bad_file_leave_the_python_path(tmp_path):
    empty = tmp_path / "shipped"
    none = load(rk4_source, shipped=empty, cache=tmp_path / "cache", compiler=None)
    assert none.function is None and none.origin.endswith("and no C compiler")
    outside = load(rk4_source, shipped=empty, cache=None, compiler=("cc",))
    assert outside.function is None and "no build cache (not run from the repository)" in outside.origin
    broken = tmp_path / "cc"
    broken.write_text("#!/bin/sh\necho 'cc: cannot compile' >&2\nexit 1\n")
    broken.chmod(0o755)
    failed = load(rk4_source, shipped=empty, cache=tmp_path / "cache", compiler=(str(broken),))
    assert failed.function is None and "did not build" in failed.origin and "cc: cannot compile" in failed.origin
    empty.mkdir()
    name = rk4_source().name
    (empty / f"{name}{codegen.EXT_SUFFIX}").write_bytes(b"not a shared object")
    bad = load(rk4_source, shipped=empty, cache=None)
    assert bad.function is None and "did not load" in bad.origin


def test_without_the_kernel_the_plant_steps_in_python(python_only):
    core = ArmPlantCore(q0=(0.0, 0.5, -1.0), substeps=2)
    assert core.kernel is None
    x = core.x
    core.step((10.0, 200.0, 20.0), 1e-3)
    assert core.x == rk4_step(ArmModel(), x, (10.0, 200.0, 20.0), 1e-3, 2)


@pytest.mark.parametrize("qd0, error, match", [
    ((1e150, 1e150, 1e150), FloatingPointError, r"plant state diverged to \(nan"),
    ((1e300, 0.0, 0.0), ValueError, "math domain error"),      # math.cos(inf) inside the step
])
def test_where_the_kernel_diverges_python_decides(step, monkeypatch, qd0, error, match):
    cores = [ArmPlantCore(q0=(0.0, 0.3, -1.0), qd0=qd0)]
    monkeypatch.setattr(kernel, "compiled_step", lambda kernels=None: Loaded(None, "disabled by the test"))
    cores.append(ArmPlantCore(q0=(0.0, 0.3, -1.0), qd0=qd0))
    assert cores[0].kernel is step and cores[1].kernel is None
    for core in cores:
        with pytest.raises(error, match=match):
            core.step((0.0, 0.0, 0.0), 1e-3)
        assert core.x == (0.0, 0.3, -1.0, *qd0)              # a refused step changes nothing


def test_inputs_the_kernel_refuses_go_to_python(step):
    core = ArmPlantCore(q0=(0.0, 0.5, -1.0))
    x = core.x
    for tau in [(Fraction(1, 3), 100, np.float64(2.5)), [0, 0, 0]]:
        core.x = x
        core.step(tau, 1e-3)
        assert core.x == rk4_step(ArmModel(), x, core.model.saturate(tau), 1e-3)
    core.x = x
    core.step((0.0, 0.0, 0.0), 1)                            # an int dt: Python's int division decides
    assert core.x == rk4_step(ArmModel(), x, (0.0, 0.0, 0.0), 1)
    with pytest.raises(TypeError, match="tau: expected a float, got Fraction"):
        step(x, (Fraction(1, 3), 0.0, 0.0), 1e-3, 1, core.model.inertial, core.model.friction)
    with pytest.raises(ValueError, match="x must have 6 entries, got 5"):
        step(x[:5], (0.0, 0.0, 0.0), 1e-3, 1, core.model.inertial, core.model.friction)
    with pytest.raises(ValueError, match="substeps must be >= 1, got 0"):
        step(x, (0.0, 0.0, 0.0), 1e-3, 0, core.model.inertial, core.model.friction)


def test_the_plant_fmu_carries_the_kernels_and_its_copy_finds_them(fmus, compiler, tmp_path):
    step_file, tip_file = (f"resources/fmu_common/compiled/{source().name}{codegen.EXT_SUFFIX}"
                           for source in (rk4_source, tip_source))
    with zipfile.ZipFile(fmus["ArmPlant"]) as z:
        shipped = [n for n in z.namelist() if n.startswith("resources/fmu_common/compiled/")]
        assert sorted(shipped) == sorted([step_file, tip_file])
        z.extractall(tmp_path)
    code = ("from fmu_plant.kernel import compiled_step, compiled_tip\nfrom fmu_common.codegen import CACHE\n"
            "from fmu_plant.plant import ArmPlantCore\n"
            "core = ArmPlantCore(q0=(0.1, 0.5, -1.0), qd0=(0.3, -0.2, 0.4))\n"
            "print(CACHE, compiled_step().origin, compiled_tip().origin, core.kernel is compiled_step().function,\n"
            "      core.tip_kernel is compiled_tip().function, core.tip() == core.model.tip(*core.x))\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "resources")}
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["None", str(tmp_path / step_file), str(tmp_path / tip_file), "True", "True", "True"]


RUN_FMU = """import sys
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=0.5, step_size=1e-3, start_values={"tau[2]": 350.0, "tau[3]": 80.0})
print(" ".join(repr(float(r[f"q[{i}]"][-1])) for i in (1, 2, 3)))
print(sys.modules["fmu_plant.kernel"].compiled_step().origin)     # the FMU's own copy: how it stepped
"""


def run_alone(code: str, fmu, cwd) -> tuple[list[str], str]:
    """The last two lines of what ``code`` prints (the first split), ``code`` run with the FMU's path as its
    argument in a fresh interpreter without the repository on its path (so the FMU imports its own copies);
    fmpy prints what the FMU logs (a controller started off its reference warns) before them."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([sys.executable, "-c", code, str(fmu)], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    values, origin = res.stdout.splitlines()[-2:]
    return values.split(), origin


def run_fmu_alone(fmu, cwd) -> tuple[list[str], str]:
    """The plant FMU's final joint angles and where its RK4 step came from, run alone (:func:`run_alone`)."""
    return run_alone(RUN_FMU, fmu, cwd)


@pytest.mark.parametrize("broken", [False, True])
def test_a_plant_fmu_built_without_a_compiler_runs_in_python_with_the_same_result(fmus, tmp_path, broken):
    cc = "false" if broken else str(tmp_path / "no-such-cc")          # a compiler that fails, or none
    res = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(tmp_path), "--check", "ArmPlant"],
                         env={**os.environ, "CC": cc, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                         timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    warned = ("RuntimeWarning: ArmPlant.fmu: the compiled code of fmu_plant.kernel did not build "
              "(the FMU computes in Python)")
    assert (warned in res.stderr and "failed (1)" in res.stderr) == broken, res.stderr
    plain = tmp_path / "ArmPlant.fmu"
    with zipfile.ZipFile(plain) as z:
        assert [n for n in z.namelist() if "compiled" in n] == []
        z.extractall(tmp_path / "x")
    code = "from fmu_plant.kernel import compiled_step\nprint(compiled_step().origin)\n"
    found = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                           env={**os.environ, "PYTHONPATH": str(tmp_path / "x" / "resources")}, check=False)
    assert found.returncode == 0, found.stderr
    assert "and no build cache (not run from the repository)" in found.stdout
    (python, origin), (compiled, shipped) = run_fmu_alone(plain, tmp_path), run_fmu_alone(fmus["ArmPlant"], tmp_path)
    assert "no build cache" in origin and shipped.endswith(f"/resources/fmu_common/compiled/{rk4_source().name}"
                                                               f"{codegen.EXT_SUFFIX}")
    assert len(python) == 3 and python == compiled
    assert float(python[1]) != pytest.approx(build_scenario("exp2", "mass").q0[1], abs=1e-3)   # it moved


TWO_FMUS = """import gc, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
units = []
for path in sys.argv[1:]:
    md = read_model_description(path)
    unit = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=md.modelName)
    unit.instantiate()
    unit.setupExperiment(startTime=0.0)
    unit.enterInitializationMode()
    unit.exitInitializationMode()
    unit.doStep(0.0, 1e-3)
    units.append(unit)
print(sys.modules["fmu_plant"].__file__)
gc.collect()                   # the live cores only (not a core the slaves built and dropped in a reference cycle)
for core in gc.get_objects():
    if type(core).__name__ in ("ArmPlantCore", "TaskSpaceControllerCore"):
        print(type(core).__name__, core.kernel is not None, getattr(core, "tip_kernel", 0) is not None)
for unit in units:
    unit.terminate()
    unit.freeInstance()
"""


def test_sys_path_entries_that_cannot_be_examined_are_skipped(monkeypatch, tmp_path):
    """A name too long for the file system, bytes, or a directory without permission on ``sys.path`` (Python's
    import skips them) leave the search for shipped modules and a plant core's construction as they were."""
    locked = tmp_path / "locked"
    (locked / "fmu_plant" / "compiled").mkdir(parents=True)
    locked.chmod(0)
    try:
        monkeypatch.setattr(sys, "path", [*sys.path, "/tmp/" + "x" * 300, b"/tmp", str(locked), 3])
        dirs = codegen.shipped_dirs()              # raised OSError (name too long) or TypeError (bytes) before
        assert all(isinstance(d, Path) and d.is_dir() for d in dirs)
        assert load(rk4_source, shipped=dirs, cache=None).origin
        core = ArmPlantCore(q0=(0.0, 0.5, -1.0))
        core.step((1.0, 2.0, 3.0), 1e-3)
        assert core.x != (0.0, 0.5, -1.0, 0.0, 0.0, 0.0)
    finally:
        locked.chmod(0o755)


@pytest.mark.parametrize("first", ["ArmPlant", "TaskSpaceController"])
def test_fmus_loaded_into_one_interpreter_each_find_their_compiled_code(fmus, tmp_path, first):
    """A host that does not have the repository imports ``fmu_plant`` from the first FMU it loads; the second
    FMU's modules are found in its own resources (on ``sys.path``), whichever came first."""
    order = [first, "TaskSpaceController" if first == "ArmPlant" else "ArmPlant"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([sys.executable, "-c", TWO_FMUS, *(str(fmus[n]) for n in order)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    package, *cores = res.stdout.splitlines()
    assert "/resources/fmu_plant/" in package and str(ROOT) not in package
    assert sorted(set(cores)) == ["ArmPlantCore True True", "TaskSpaceControllerCore True True"]


def test_a_plant_core_pickles_and_finds_its_kernel_again_where_it_is_unpickled(step, tmp_path):
    core = ArmPlantCore(q0=(0.0, 0.5, -1.0), substeps=2)
    core.step((10.0, 200.0, 20.0), 1e-3)
    blob = tmp_path / "core.pkl"
    blob.write_bytes(pickle.dumps(core))
    code = ("import pickle, sys\n"
            "core = pickle.loads(open(sys.argv[1], 'rb').read())\n"
            "print(core.kernel is not None, core.tip_kernel is not None, core.substeps, repr(core.x))\n"
            "core.step((10.0, 200.0, 20.0), 1e-3)\n"
            "print(repr(core.x))\n")
    res = subprocess.run([sys.executable, "-c", code, str(blob)], env={**os.environ, "PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    x = core.x
    core.step((10.0, 200.0, 20.0), 1e-3)
    assert res.stdout.splitlines() == [f"True True 2 {x!r}", repr(core.x)]
    python = pickle.loads(pickle.dumps(ArmPlantCore(integrator="solve_ivp")))
    assert python.kernel is None and python.integrator == "solve_ivp"
    assert python.tip_kernel is core.tip_kernel is not None          # the tip kinematics do not depend on it


# ---------------------------------------------------------------------- the tip kinematics
def random_state(r: random.Random) -> tuple:
    """A state of any pose (angles up to 20 rad), velocities up to 50 rad/s, now and then an exact zero of
    either sign (where a sign could be lost)."""
    x = [r.uniform(-20.0, 20.0) for _ in range(3)] + [r.uniform(-50.0, 50.0) for _ in range(3)]
    for i in range(6):
        if r.random() < 0.1:
            x[i] = r.choice([0.0, -0.0])
    return tuple(x)


def test_the_tip_kernel_is_python_s_tip_to_the_bit(tip):
    r = random.Random(13)
    cases = 0
    for _ in range(300):
        model = ArmModel(random_arm(r).with_updates(h0=r.uniform(0.0, 1.5)))
        for _ in range(20):
            x = random_state(r)
            got = tip(x, model.geometry)
            assert hexes(got) == hexes(model.tip(*x)), (model.params, x)
            assert all(type(v) is float for part in got for v in part)
            cases += 1
    assert cases == 6000
    zero = (0.0, -0.0, 0.0, -0.0, 0.0, -0.0)
    assert hexes(tip(zero, ArmModel().geometry)) == hexes(ArmModel().tip(*zero))


class Counted:
    """A compiled function that counts its calls."""

    def __init__(self, function) -> None:
        self.function, self.calls = function, 0

    def __call__(self, *args):
        self.calls += 1
        return self.function(*args)


def test_the_plant_core_s_tip_and_outputs_use_the_kernel_and_equal_python_over_a_run(step, tip, monkeypatch):
    r = random.Random(14)
    params = random_arm(r)
    fast = ArmPlantCore(params, q0=(0.1, 0.6, -1.2), qd0=(0.5, -0.2, 0.3))
    assert fast.tip_kernel is tip
    fast.tip_kernel = counted = Counted(tip)
    disable_kernels(monkeypatch)
    slow = ArmPlantCore(params, q0=(0.1, 0.6, -1.2), qd0=(0.5, -0.2, 0.3))
    assert slow.tip_kernel is None
    for n in range(1000):
        assert hexes(fast.tip()) == hexes(slow.tip()) == hexes(fast.model.tip(*fast.x)), n
        out = fast.outputs()
        assert (out.q, out.qd, (out.p, out.v)) == (fast.x[:3], fast.x[3:], fast.tip()), n
        tau = tuple(r.uniform(-700.0, 700.0) for _ in range(3))
        fast.step(tau, 1e-3)
        slow.step(tau, 1e-3)
    assert counted.calls == 3000                          # tip, outputs and tip again, each step


def test_the_direct_simulation_records_the_plant_core_s_tip(tip, monkeypatch):
    sc = build_scenario("exp2", "mass")
    counted = Counted(tip)
    monkeypatch.setattr(kernel, "compiled_tip", lambda kernels=None: Loaded(counted, "counted by the test"))
    result = simulate_direct(sc)
    assert counted.calls == sc.n_steps + 1
    p = np.column_stack([result[f"plant.p[{i}]"] for i in (1, 2, 3)])
    x = np.column_stack([result[f"plant.{v}[{i}]"] for v in ("q", "qd") for i in (1, 2, 3)])
    assert [hexes(tuple(map(float, row))) for row in p] == [hexes(ArmModel(sc.plant).tip(*map(float, s))[0])
                                                            for s in x]


def test_a_plant_core_s_tip_follows_its_geometry(tip):
    core = ArmPlantCore(q0=(0.2, 0.5, -1.0), qd0=(0.3, -0.4, 0.6))
    before = core.tip()
    core.model.geometry = tuple(1.25 * g for g in core.model.geometry)      # l2, l3, h0 changed
    assert core.tip_kernel is tip
    assert hexes(core.tip()) == hexes(core.model.tip(*core.x))
    assert all(a != b for a, b in zip(core.tip()[0] + core.tip()[1], before[0] + before[1]))


@pytest.mark.parametrize("x, error, match", [
    ((math.inf, 0.5, -1.0, 0.0, 0.0, 0.0), ValueError, "math domain error"),    # math.cos(inf): Python raises
    ((0.1, 0.5, -1.0, math.nan, 0.0, 0.0), None, None),                          # Python's NaN velocity
    ((0.1, 0.5, -1.0, 0.0, 1.7e308, 1.7e308), None, None),                       # w2 + w3 overflows
])
def test_where_the_tip_kernel_is_not_finite_python_decides(tip, x, error, match):
    core = ArmPlantCore()
    core.x = x
    assert core.tip_kernel is tip
    assert tip(x, core.model.geometry) is None
    if error is not None:
        with pytest.raises(error, match=match):
            core.tip()
        with pytest.raises(error, match=match):
            core.outputs()
        return
    want = core.model.tip(*x)
    assert not all(map(math.isfinite, want[0] + want[1]))
    assert repr(core.tip()) == repr(want)                 # Python's values, NaN and infinities included


@pytest.mark.parametrize("x", [(0, 0.5, -1, 0, 1, 0), (0.1, 0.5, -1.0, Fraction(1, 3), 0.0, 0.0)])
def test_a_state_the_tip_kernel_refuses_goes_to_python(tip, x):
    core = ArmPlantCore()
    core.x = x
    with pytest.raises(TypeError, match="x: expected a float, got (int|Fraction)"):
        tip(x, core.model.geometry)
    assert core.tip() == core.model.tip(*x)
    with pytest.raises(ValueError, match="x must have 6 entries, got 5"):
        tip(x[:5], core.model.geometry)


class RaisedTip(ArmModel):
    """Another equation: the tip's height scaled by 1.5 (as if the Python kinematics were edited)."""

    def kinematics(self, S, w1=None, w2=None, w3=None):
        k = super().kinematics(S, w1, w2, w3)
        return (*k[:2], 1.5 * k[2], *k[3:])


class BranchingTip(ArmModel):
    def tip(self, q1, q2, q3, w1, w2, w3):
        return super().tip(q1, q2, q3, w1, w2, w3) if q2 > 0.0 else ((0.0,) * 3, (0.0,) * 3)


def test_the_tip_kernel_is_generated_from_the_python_equations(compiler, tmp_path):
    """Edit the Python kinematics: the generated module changes and equals the edited Python to the bit."""
    tip = edited_kernel(tip_source, RaisedTip, tmp_path, compiler)
    r = random.Random(15)
    for _ in range(200):
        model = RaisedTip(random_arm(r).with_updates(h0=r.uniform(0.1, 1.5)))
        x = random_state(r)
        got = tip(x, model.geometry)
        assert hexes(got) == hexes(model.tip(*x))
        assert got[0][2] != ArmModel(model.params).tip(*x)[0][2]
    with pytest.raises(TracingError, match="tracing BranchingTip's tip kinematics failed"):
        tip_source(BranchingTip)
