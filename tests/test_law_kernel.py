"""The compiled task-space law (fmu_controller.law_kernel) is the Python law to the bit, follows the Python
equations, raises Python's errors (Python decides where it refuses), and its absence leaves the Python path."""
import math
import os
import pickle
import random
import subprocess
import sys
import zipfile
from fractions import Fraction

import numpy as np
import pytest

import fmu_controller.law_kernel as law_kernel
from arm_app.direct import simulate_direct
from arm_app.scenarios import PAPER_SCENARIOS, build_scenario
from fmu_common.toolchain import find_compiler
from fmu_common.errors import InvalidInputError, SingularPoseError
from fmu_controller.controller import (ControllerConfig, TaskSpaceControllerCore, control_law, control_terms,
                                       control_torque)
from fmu_controller.law_kernel import compiled_law, law_source
from fmu_plant.arm import ArmModel
from fmu_common.codegen import EXT_SUFFIX, Loaded, TracingError, load

from conftest import ROOT, in_ci
from test_kernel import StiffGravity, random_arm, run_alone


@pytest.fixture(scope="module")
def cc():
    found = find_compiler()
    if found is None:
        (pytest.fail if in_ci() else pytest.skip)("no C compiler: the controller evaluates the Python law only")
    return found


@pytest.fixture(scope="module")
def laws(cc):
    """The compiled law without and with feedforward."""
    out = {ff: compiled_law(ff) for ff in (False, True)}
    for loaded in out.values():
        assert loaded.function is not None, loaded.origin
    return {ff: loaded.function for ff, loaded in out.items()}


@pytest.fixture
def python_only(monkeypatch):
    """Controller cores built while this is active have no compiled law (the Python path)."""
    monkeypatch.setattr(law_kernel, "compiled_law", lambda ff, kernels=None: Loaded(None, "disabled by the test"))


def random_config(r: random.Random) -> ControllerConfig:
    integral = tuple(r.random() < 0.5 for _ in range(3))
    return ControllerConfig(dx_max=tuple(r.uniform(0.002, 0.05) for _ in range(3)),
                            dv_max=tuple(r.choice([math.inf, r.uniform(0.05, 1.0)]) for _ in range(3)),
                            u_max=tuple(r.uniform(0.5, 5.0) for _ in range(3)), zeta_min=r.choice([0.0, 1.0]),
                            integral=integral, feedforward=r.random() < 0.5, nominal=random_arm(r),
                            tau_max=tuple(r.uniform(50.0, 600.0) for _ in range(3)),
                            payload_estimation=r.random() < 0.2)


def random_inputs(r: random.Random) -> tuple:
    """q, qd, p_ref, v_ref, a_ref and the integral z: regular poses mostly, now and then a singular one."""
    q = [r.uniform(-math.pi, math.pi) for _ in range(3)]
    kind = r.random()
    if kind < 0.05:
        q[2] = 0.0                                   # a straight elbow: J's determinant is exactly 0
    elif kind < 0.1:
        q[2] = r.choice([1.0, -1.0]) * r.uniform(1e-6, 2e-3)     # near it: within singular_tol or not
    qd = tuple(r.uniform(-8.0, 8.0) for _ in range(3))
    p_ref = (r.uniform(-1.5, 1.5), r.uniform(-1.5, 1.5), r.uniform(0.0, 2.0))
    rest = tuple(tuple(r.uniform(-2.0, 2.0) for _ in range(3)) for _ in range(3))
    return (tuple(q), qd, p_ref, *rest)


def raise_the_same(cores, inputs, error, match) -> None:
    """Each core's ``evaluate(*inputs)`` raises ``error`` matching ``match``, all with the same message."""
    messages = []
    for core in cores:
        with pytest.raises(error, match=match) as info:
            core.evaluate(*inputs)
        messages.append(str(info.value))
    assert len(set(messages)) == 1, messages


def hexes(values) -> list[str]:
    return [float(v).hex() for v in values]


def outcome(core, inputs):
    """The output of ``core.evaluate`` as exact text (every float in hex), or its error (type and message)."""
    try:
        out = core.evaluate(*inputs)
    except (SingularPoseError, FloatingPointError, InvalidInputError, ValueError, ZeroDivisionError) as exc:
        return type(exc), str(exc)
    return ([hexes(v) for v in (out.tau, out.e, out.ed, out.u)], out.saturated, out.singular,
            float(out.m_load_hat).hex(), out.measured)


def test_the_compiled_arithmetic_is_control_terms_and_control_torque_to_the_bit(laws):
    r = random.Random(20)
    compared = refused = 0
    for _ in range(200):
        cfg = random_config(r)
        core = TaskSpaceControllerCore(cfg)
        m = core.model
        for _ in range(30):
            q, qd, p_ref, v_ref, a_ref, z = random_inputs(r)
            got = laws[cfg.feedforward](q, qd, p_ref, v_ref, a_ref, z, core.gain_values, m.geometry, m.inertial,
                                        m.friction)
            try:
                S, e, ed, u, x = control_terms(m, core.gains, cfg.feedforward, q, qd, p_ref, v_ref, a_ref, z)
                want = (S, e, ed, u, control_torque(m, q, qd, S, x))
            except ZeroDivisionError:
                want = None
            if want is None or not all(map(math.isfinite, (v for part in want for v in part))):
                assert got is None, (cfg, q)
                refused += 1
                continue
            assert [len(part) for part in got] == [9, 3, 3, 3, 3]
            assert [hexes(part) for part in got] == [hexes(part) for part in want], (cfg, q, qd)
            assert all(type(v) is float for part in got for v in part)
            compared += 1
    assert compared > 5000 and refused > 100          # exact zeros of the straight elbow: Python divides by 0


def test_the_controller_core_with_the_compiled_law_is_the_python_core_to_the_bit(laws):
    """Random gains, nominal arms, feedforward and integral on or off, payload estimation now and then:
    every output (all floats compared in hex) and every error is Python's."""
    r = random.Random(21)
    kinds = set()
    for _ in range(200):
        cfg = random_config(r)
        fast, slow = TaskSpaceControllerCore(cfg), TaskSpaceControllerCore(cfg)
        slow.kernel = None
        assert fast.kernel is laws[cfg.feedforward]
        for _ in range(30):
            *inputs, z = random_inputs(r)
            fast.z = slow.z = z
            got, want = outcome(fast, inputs), outcome(slow, inputs)
            assert got == want, (cfg, inputs)
            kinds |= {got[0]} if isinstance(got[0], type) else {(cfg.feedforward, any(cfg.integral)), got[1]}
    assert kinds >= {SingularPoseError, (True, True), (True, False), (False, True), (False, False), True, False}


@pytest.mark.parametrize("scenario", PAPER_SCENARIOS)
def test_direct_simulation_is_unchanged_to_the_bit(laws, monkeypatch, scenario):
    sc = build_scenario(scenario, "mass")
    assert sc.make_controller().kernel is laws[sc.controller.feedforward]
    compiled = simulate_direct(sc)
    monkeypatch.setattr(law_kernel, "compiled_law", lambda ff, kernels=None: Loaded(None, "disabled by the test"))
    assert sc.make_controller().kernel is None
    python = simulate_direct(sc)
    assert compiled.dtype == python.dtype and len(compiled) == sc.n_steps + 1
    for name in python.dtype.names:
        assert compiled[name].tobytes() == python[name].tobytes(), name


POSES = {
    # the elbow exactly straight: the compiled solve divides by 0, returns None, Python's check raises
    "straight elbow": ((0.3, 0.5, 0.0), SingularPoseError, r"singular pose q = \(0\.3, 0\.5, 0\) rad: elbow straight"),
    # near it: the compiled result is finite, the pose check on its shape raises
    "near straight": ((0.3, 0.5, 1e-4), SingularPoseError, r"\|sin q3\| = 1\.000e-04 < 1\.000e-03"),
    # the tip on the waist axis (l2 = l3): r = l2 (cos q2 + cos(q2 + q3)) ~ 0
    "tip on the axis": ((0.2, 1.0, math.pi - 2.0), SingularPoseError, "the tip is .* m from the waist axis"),
}


@pytest.mark.parametrize("pose", POSES)
def test_a_singular_pose_raises_pythons_error(laws, pose):
    q, error, match = POSES[pose]
    cores = [TaskSpaceControllerCore(), TaskSpaceControllerCore()]
    cores[1].kernel = None
    m, inputs = cores[0].model, (q, (0.1, 0.2, 0.3), (0.5, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    terms = laws[True](*inputs, (0.0, 0.0, 0.0), cores[0].gain_values, m.geometry, m.inertial, m.friction)
    assert (terms is None) == (pose == "straight elbow")
    raise_the_same(cores, inputs, error, match)


@pytest.mark.parametrize("q, qd, a_ref, error, match", [
    ((0.1, 0.6, -1.2), (1e200, 1e200, 1e200), (0.0, 0.0, 0.0), FloatingPointError,
     r"control law gave non-finite torque \(nan, nan, nan\) at q = \(0\.1, 0\.6, -1\.2\)"),
    ((0.1, 1e308, 1e308), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), ValueError, "math domain error"),   # cos(inf)
    ((0.1, 0.6, -1.2), (0.0, math.nan, 0.0), (0.0, 0.0, 0.0), InvalidInputError, r"input qd\[2\] = nan"),
    ((0.1, 0.6, -1.2), (0.0, 0.0, 0.0), (0.0, math.inf, 0.0), InvalidInputError, r"input a_ref\[2\] = inf"),
])
@pytest.mark.parametrize("feedforward", [False, True])
def test_where_the_compiled_law_gives_no_finite_result_python_decides(laws, q, qd, a_ref, error, match,
                                                                         feedforward):
    cores = [TaskSpaceControllerCore(ControllerConfig(feedforward=feedforward)) for _ in range(2)]
    cores[1].kernel = None
    m, inputs = cores[0].model, (q, qd, (0.5, 0.0, 1.0), (0.0, 0.0, 0.0), a_ref)
    assert laws[feedforward](*inputs, (0.0, 0.0, 0.0), cores[0].gain_values, m.geometry, m.inertial,
                             m.friction) is None
    raise_the_same(cores, inputs, error, match)


def test_a_non_finite_integral_gives_pythons_error(laws):
    cores = [TaskSpaceControllerCore(ControllerConfig(integral=(True, False, False))) for _ in range(2)]
    cores[1].kernel = None
    for core in cores:
        core.set_state((math.inf, 0.0, 0.0))
        with pytest.raises(FloatingPointError, match=r"non-finite torque \(inf, nan, nan\) at q = \(0\.1, 0\.6, -1"):
            core.evaluate((0.1, 0.6, -1.2), (0.0, 0.0, 0.0), (0.5, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_inputs_the_compiled_law_refuses_go_to_python(laws):
    fast, slow = TaskSpaceControllerCore(), TaskSpaceControllerCore()
    slow.kernel = None
    rest = ((0.5, 0.0, 1.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.2))
    for q in [(0, 1, -1), (Fraction(1, 10), 0.6, -1.2), [0.1, 0.6, -1.2], np.array([0.1, 0.6, -1.2]),
              (np.float64(0.1), 0.6, -1.2)]:
        qd = (0.1, 0.2, 0.3)
        assert outcome(fast, (q, qd, *rest)) == outcome(slow, (q, qd, *rest)), q
    m = fast.model
    with pytest.raises(TypeError, match="q: expected a float, got int"):
        laws[True]((0, 1, -1), (0.1, 0.2, 0.3), *rest, (0.0, 0.0, 0.0), fast.gain_values, m.geometry, m.inertial,
                   m.friction)
    with pytest.raises(ValueError, match="gains must have 9 entries, got 3"):
        laws[True]((0.1, 0.6, -1.2), (0.1, 0.2, 0.3), *rest, (0.0, 0.0, 0.0), (1.0, 2.0, 3.0), m.geometry,
                   m.inertial, m.friction)
    with pytest.raises(TypeError, match="takes 10 arguments, got 2"):
        laws[True]((0.1, 0.6, -1.2), (0.1, 0.2, 0.3))
    for core in (fast, slow):
        with pytest.raises(ValueError, match="not enough values to unpack"):
            core.evaluate((0.1, 0.6), (0.1, 0.2, 0.3), *rest)


def test_the_compiled_law_is_generated_from_the_python_equations(cc, tmp_path):
    """Edit the Python equation: the generated module changes and equals the edited Python to the bit."""
    for ff in (False, True):
        plain, stiff = law_source(ff), law_source(ff, StiffGravity)
        assert plain.name != stiff.name and plain.name.startswith("_arm_law_ff_" if ff else "_arm_law_")
        assert "0x1.8000000000000p+0" in stiff.text and "0x1.8000000000000p+0" not in plain.text
    assert law_source(False).name != law_source(True).name
    loaded = load(law_source, True, StiffGravity, shipped=None, cache=tmp_path, compiler=cc)
    assert loaded.function is not None and loaded.origin.startswith(str(tmp_path / law_source(True, StiffGravity).name))
    r = random.Random(22)
    cfg = ControllerConfig()
    core = TaskSpaceControllerCore(cfg)
    for _ in range(200):
        model = StiffGravity(random_arm(r).with_updates(g=9.81))
        q, qd, p_ref, v_ref, a_ref, z = random_inputs(r)
        q = (q[0], q[1], r.uniform(0.3, 2.8))                   # regular
        got = loaded.function(q, qd, p_ref, v_ref, a_ref, z, core.gain_values, model.geometry, model.inertial,
                              model.friction)
        S, e, ed, u, x = control_terms(model, core.gains, True, q, qd, p_ref, v_ref, a_ref, z)
        assert got == (S, e, ed, u, control_torque(model, q, qd, S, x))
        plain = ArmModel(model.params)
        assert got[4] != control_torque(plain, q, qd, S, x)
    # a core whose nominal model is not the plain ArmModel stays on the Python path (found again when unpickled)
    core.model = StiffGravity()
    assert pickle.loads(pickle.dumps(core)).kernel is None


class Branching(ArmModel):
    def jacobian_solve(self, S, x1, x2, x3):
        return super().jacobian_solve(S, x1, x2, x3) if S[7] != 0.0 else (0.0, 0.0, 0.0)


def test_an_untraceable_law_gives_no_compiled_law_and_says_why(cc, tmp_path):
    with pytest.raises(TracingError, match=r"a truth test on the traced Boolean b\d+: the kernel has no branches"):
        law_source(True, Branching)
    loaded = load(law_source, True, Branching, shipped=None, cache=tmp_path, compiler=cc)
    assert loaded.function is None and "the kernel has no branches" in loaded.origin
    assert list(tmp_path.iterdir()) == []


def test_without_a_compiler_or_the_kernel_the_controller_evaluates_in_python(python_only, tmp_path):
    none = load(law_source, False, shipped=tmp_path, cache=tmp_path / "cache", compiler=None)
    assert none.function is None and none.origin.endswith("and no C compiler")
    core = TaskSpaceControllerCore(ControllerConfig(integral=(True, True, True)))
    assert core.kernel is None
    core.z = (0.01, -0.02, 0.03)
    inputs = ((0.1, 0.6, -1.2), (0.1, 0.2, 0.3), (0.5, 0.0, 1.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.2))
    cfg = core.config
    assert core.evaluate(*inputs) == control_law(core.model, core.gains, cfg.feedforward, cfg.singular_tol,
                                                 cfg.tau_max, *inputs, core.z)


def test_a_controller_core_pickles_and_finds_its_compiled_law_again(laws):
    core = TaskSpaceControllerCore(ControllerConfig(feedforward=False, integral=(True, True, True)))
    core.set_state((0.01, -0.02, 0.03))
    copy = pickle.loads(pickle.dumps(core))
    assert copy.kernel is laws[False] and copy.z == core.z
    inputs = ((0.1, 0.6, -1.2), (0.1, 0.2, 0.3), (0.5, 0.0, 1.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.2))
    assert outcome(copy, inputs) == outcome(core, inputs)


RUN_CONTROLLER = """import sys
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=0.2, step_size=1e-3,
                 start_values={"p_ref[1]": 0.9, "qd[2]": 0.4, "a_ref[3]": 0.5, "v_ref[1]": -0.1})
print(" ".join(repr(float(r[f"{name}[{i}]"][-1])) for name in ("tau", "e", "u") for i in (1, 2, 3)))
print(sys.modules["fmu_controller.law_kernel"].compiled_law(True).origin)   # the FMU's own copy: how it ran
"""


def test_the_controller_fmu_carries_the_compiled_law_and_the_plant_fmu_does_not(fmus):
    names = {f"resources/fmu_common/compiled/{law_source(ff).name}{EXT_SUFFIX}" for ff in (False, True)}
    with zipfile.ZipFile(fmus["TaskSpaceController"]) as z:
        assert {n for n in z.namelist() if "/compiled/" in n} == names
    with zipfile.ZipFile(fmus["ArmPlant"]) as z:
        assert not any("_arm_law" in n for n in z.namelist())


def test_a_controller_fmu_built_without_a_compiler_evaluates_in_python_with_the_same_result(fmus, tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(tmp_path), "--check",
                          "TaskSpaceController"], env={**os.environ, "CC": str(tmp_path / "no-such-cc"),
                                                       "PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    plain = tmp_path / "TaskSpaceController.fmu"
    with zipfile.ZipFile(plain) as z:
        assert [n for n in z.namelist() if "compiled" in n] == []
    (python, origin), (compiled, shipped) = run_alone(RUN_CONTROLLER, plain, tmp_path), \
        run_alone(RUN_CONTROLLER, fmus["TaskSpaceController"], tmp_path)
    assert "no build cache (not run from the repository)" in origin
    assert shipped.endswith(f"/resources/fmu_common/compiled/{law_source(True).name}{EXT_SUFFIX}")
    assert len(python) == 9 and python == compiled
    assert abs(float(python[1])) > 1.0 and abs(float(python[6])) > 1.0     # a real command, not zeros
