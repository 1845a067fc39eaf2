"""The compiled stepping loop (cosim/exchange.c) against the master's Python loop: the same results to the
bit, the same failures with the same rows before them, stop requests, and the choice of executor."""
import ctypes
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim import master
from cosim.master import CoSimulation, ConfigurationError, GaussSeidel, SimulationError
from cosim.native_exchange import unavailable
from cosim.results import MemoryRecorder, Observer, RunInterrupted, StopRequest
from arm_app.scenarios import build_scenario
from arm_app.systems import RECORD, scenario_system

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.fmu


def run(system, sc, algorithm, executor, **kw):
    sim = CoSimulation(system, sc.h, algorithm, record=RECORD, executor=executor)
    return sim, sim.run(sc.t_end, **kw)


def test_the_compiled_loop_is_available_where_a_compiler_is():
    assert unavailable() == ""


@pytest.mark.parametrize("name, payload", [("exp1", "mass"), ("exp2", "mass"), ("exp2-integral", "weight")])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_compiled_and_python_loops_give_the_same_bits(fmus, name, payload, algorithm):
    sc = build_scenario(name, payload)
    system = scenario_system(sc, fmus)
    (py_sim, py), (c_sim, c) = (run(system, sc, algorithm, ex) for ex in ("python", "native"))
    assert (py_sim.executed_by, c_sim.executed_by) == ("python", "native")
    assert py.dtype == c.dtype and len(c) == sc.n_steps + 1
    for col in py.dtype.names:
        assert np.array_equal(py[col], c[col]), col
    assert np.array_equal(c["time"], np.arange(sc.n_steps + 1) * sc.h)      # t = t0 + n h


def test_auto_takes_the_compiled_loop_and_a_custom_step_the_python_one(fmus):
    class Counting(GaussSeidel):
        name = "counting"
        steps = 0

        def step(self, t, h):
            self.steps += 1
            super().step(t, h)

    sc = build_scenario("exp2", "mass", {"t_end": 0.02})
    system = scenario_system(sc, fmus)
    sim = CoSimulation(system, sc.h, record=RECORD)
    sim.run(sc.t_end)
    assert sim.executed_by == "native"
    alg = Counting()
    sim = CoSimulation(system, sc.h, alg, record=RECORD)
    sim.run(sc.t_end)
    assert (sim.executed_by, alg.steps) == ("python", sc.n_steps)
    with pytest.raises(ConfigurationError, match=r"executor 'native' cannot run here: algorithm 'counting' "
                                                 r"overrides Algorithm.step"):
        CoSimulation(system, sc.h, Counting(), executor="native")
    with pytest.raises(ConfigurationError, match=r"executor must be one of \('auto', 'native', 'python'\), "
                                                 r"got 'fast'"):
        CoSimulation(system, sc.h, executor="fast")


def test_a_failed_step_is_reported_alike_after_the_same_rows(fmus):
    """A plant started with a straight elbow: the controller's Jacobian is singular, it discards its doStep."""
    sc = build_scenario("exp2", "mass", {"t_end": 1.0})
    system = scenario_system(sc, fmus)
    results = {}
    for executor in ("python", "native"):
        memory = MemoryRecorder()
        failing = system.replace_unit("plant", parameters={**system.unit("plant").parameters, "q0[3]": 0.0})
        with pytest.raises(SimulationError) as info:
            run(failing, sc, "gauss-seidel", executor, observers=[memory])
        results[executor] = str(info.value), memory.result()
    (py_msg, py_rows), (c_msg, c_rows) = results["python"], results["native"]
    assert c_msg == py_msg and "controller: fmi2DoStep failed with status 2 (discard) at t = 0" in c_msg
    assert len(c_rows) == len(py_rows) == 1
    assert all(np.array_equal(py_rows[c], c_rows[c]) for c in py_rows.dtype.names)


def test_a_failed_exchange_call_is_reported_alike_after_the_same_rows(fmus, monkeypatch):
    """A plant whose fmi2GetReal returns fmi2Error from its 301st call (a C callback: the compiled loop calls
    it as it calls the library's function)."""
    original = master.raw_calls
    prototype = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)
    keep = []

    def raw_calls(unit):
        raw = original(unit)
        if unit.name != "plant":
            return raw
        calls = counts[len(counts) - 1]

        def get_real(component, refs, n, values):
            calls[0] += 1
            if calls[0] > 300:
                return 3
            return raw.get_real(ctypes.c_void_p(component), ctypes.c_void_p(refs), ctypes.c_size_t(n),
                                ctypes.c_void_p(values))
        callback = prototype(get_real)
        keep.append(callback)
        return replace(raw, get_real=callback)

    monkeypatch.setattr(master, "raw_calls", raw_calls)
    sc = build_scenario("exp2", "mass", {"t_end": 1.0})
    system = scenario_system(sc, fmus)
    results, counts = {}, []
    for executor in ("python", "native"):
        memory = MemoryRecorder()
        counts.append([0])
        with pytest.raises(SimulationError) as info:
            run(system, sc, "jacobi", executor, observers=[memory])
        results[executor] = str(info.value), memory.result()
    assert counts == [[301], [301]]                      # nothing is called on the plant's getReal after it failed
    (py_msg, py_rows), (c_msg, c_rows) = results["python"], results["native"]
    assert c_msg == py_msg
    assert "reading outputs failed" in c_msg and "plant: fmi2GetReal failed with status 3 (error)" in c_msg
    # the initial propagation reads the plant once: step 299 is the first whose exchange fails
    assert len(c_rows) == len(py_rows) == 300
    assert all(np.array_equal(py_rows[c], c_rows[c]) for c in py_rows.dtype.names)


class StopAfter(Observer):
    """Asks the run to stop once it has seen ``n`` rows (as a signal handler would, between calls)."""

    def __init__(self, stop, n):
        self.stop, self.n, self.seen = stop, n, 0

    def observe(self, time, values):
        self.seen += 1
        if self.seen >= self.n:
            self.stop.reason = "asked to stop"


def test_a_stop_request_ends_the_compiled_loop_at_a_block_boundary(fmus):
    sc = build_scenario("exp2", "mass", {"t_end": 2.0})
    system = scenario_system(sc, fmus)
    full = run(system, sc, "gauss-seidel", "python")[1]
    stop, memory = StopRequest(), MemoryRecorder()
    with pytest.raises(RunInterrupted, match=r"asked to stop at t = 0\.[0-9]+ s") as info:
        run(system, sc, "gauss-seidel", "native", observers=[memory, StopAfter(stop, 300)], stop=stop)
    rows = memory.result()
    # the request made with the 300th row ends the run at the end of that row's block (at most BLOCK steps)
    assert 300 <= len(rows) <= 300 + CoSimulation.BLOCK and info.value.time == rows["time"][-1]
    assert all(np.array_equal(rows[c], full[c][:len(rows)]) for c in rows.dtype.names)


def test_without_a_compiler_the_master_steps_in_python(fmus, tmp_path):
    # the FMUs built here are passed in: a build under the missing compiler would replace them
    code = """
import json, sys
from cosim.master import CoSimulation, ConfigurationError
from cosim.native_exchange import unavailable
from arm_app.scenarios import build_scenario
from arm_app.systems import scenario_system
sc = build_scenario("exp2", "mass", {"t_end": 0.01})
system = scenario_system(sc, json.loads(sys.argv[1]))
sim = CoSimulation(system, sc.h)
sim.run(sc.t_end)
print(unavailable())
print(sim.executed_by)
try:
    CoSimulation(system, sc.h, executor="native")
except ConfigurationError as exc:
    print(exc)
"""
    env = {**os.environ, "CC": str(tmp_path / "no-such-cc"), "PYTHONPATH": str(ROOT)}
    paths = json.dumps({name: str(path) for name, path in fmus.items()})
    out = subprocess.run([sys.executable, "-c", code, paths], env=env, cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=300).stdout.splitlines()
    assert out[0] == "no C compiler found (the master steps in Python)"
    assert out[1] == "python"
    assert "executor 'native' cannot run here: no C compiler found" in out[2]


@pytest.mark.parametrize("t0", [0.1, 1 / 3])
def test_the_times_are_the_python_loops_from_any_start(fmus, t0):
    """t_n = t0 + n h: with t0 != 0 a fused multiply-add would round differently (the loop is compiled without)."""
    sc = build_scenario("exp2", "mass", {"t_end": 0.3})
    system = scenario_system(sc, fmus)
    res = [CoSimulation(system, sc.h, "gauss-seidel", record=RECORD, executor=ex).run(t0 + sc.t_end, t0=t0)
           for ex in ("python", "native")]
    assert np.array_equal(res[0]["time"], res[1]["time"])
    assert np.array_equal(res[1]["time"], t0 + np.arange(sc.n_steps + 1) * sc.h)
    assert all(np.array_equal(res[0][c], res[1][c]) for c in res[0].dtype.names)


def test_releasing_the_gil_gives_the_same_bits(fmus, monkeypatch):
    """The loop keeps the GIL for pythonfmu units; the path that releases it (other FMUs) computes the same."""
    bound = []

    def releasing(*args, hold_gil):
        bound.append(hold_gil)
        return master_native_exchange(*args, hold_gil=False)

    master_native_exchange = master.NativeExchange
    monkeypatch.setattr(master, "NativeExchange", releasing)
    sc = build_scenario("exp2-integral", "mass", {"t_end": 0.5})
    system = scenario_system(sc, fmus)
    py = run(system, sc, "jacobi", "python")[1]
    c = run(system, sc, "jacobi", "native")[1]
    assert bound == [True]
    assert all(np.array_equal(py[col], c[col]) for col in py.dtype.names)


def test_native_refuses_units_it_cannot_call_from_c(fmus, monkeypatch):
    original = master.raw_calls

    def raw_calls(unit):             # a Python function in place of the library's fmi2DoStep
        raw = original(unit)
        return replace(raw, do_step=lambda c, t, h, flag: raw.do_step(c, t, h, flag))

    monkeypatch.setattr(master, "raw_calls", raw_calls)
    sc = build_scenario("exp2", "mass", {"t_end": 0.01})
    system = scenario_system(sc, fmus)
    sim, r = run(system, sc, "gauss-seidel", "auto")
    assert sim.executed_by == "python" and len(r) == 11
    with pytest.raises(ConfigurationError, match="executor 'native' cannot run this system: an operation of the "
                                                 "exchange or a unit's FMI function cannot be called from C"):
        run(system, sc, "gauss-seidel", "native")
