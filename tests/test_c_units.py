"""The closed loop through the Python-free C FMUs (:mod:`arm_app.build_c`): every scenario and controller, in both
algorithms, through all-C FMUs, through the pythonfmu FMUs and through mixes, equal to each other and to the
direct simulation to the bit; the payload estimate (exp2-estimation) the same to the bit through the FMI 2.0 C,
the FMI 3.0 C and the pythonfmu units; each C unit's FMU state round-trips to the bit, also mid-estimation; the
configurations the Python cores refuse are refused by the C units at fmi2ExitInitializationMode with the same
reason."""
import re
import shutil

import numpy as np
import pytest

from arm_app import build_c
from arm_app.direct import simulate_direct
from arm_app.wiring import COLUMNS
from arm_app.scenarios import build_scenario
from arm_app.systems import scenario_system, simulate_fmus

T_END = 0.4
CASES = {  # id -> (scenario, payload, overrides)
    "exp1": ("exp1", "mass", {}),
    "exp2-mass": ("exp2", "mass", {}),
    "exp2-weight": ("exp2", "weight", {}),
    "exp2-integral-mass": ("exp2-integral", "mass", {}),
    "exp2-integral-weight": ("exp2-integral", "weight", {}),
    "joint-pid": ("exp2", "mass", {"controller": "joint-pid"}),
    "computed-torque-weight": ("exp2-integral", "weight", {"controller": "computed-torque"}),
    # a velocity weight on z, the lift (dv_max[3] finite), none on x and y (the FMI value 0 for the inf)
    "dv-max-z": ("exp2-integral", "mass", {"controller.dv_max[3]": 0.5}),
    "exp2-estimation-mass": ("exp2-estimation", "mass", {}),
    # the estimator's own tuning (no rule), the estimate starting off its bounds' middle
    "exp2-estimation-weight": ("exp2-estimation", "weight", {"controller.estimator_bandwidth": 7.0,
                                                            "controller.regressor_bandwidth": 33.0,
                                                            "controller.m_load_hat0": 3.0}),
}
# which units are C: all, none and two mixes
MIXES = {"all-c": ("plant", "controller", "trajectory"), "pythonfmu": (), "c-plant-trajectory": ("plant", "trajectory"),
         "c-controller": ("controller",)}


@pytest.fixture(scope="module")
def c_fmus(fmus):
    built = build_c.ensure_built()
    assert sorted(built) == sorted(build_c.C_FMUS)
    return built


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("case", list(CASES))
def test_every_mix_of_c_and_pythonfmu_units_gives_the_direct_simulation_to_the_bit(fmus, c_fmus, case, algorithm):
    name, payload, overrides = CASES[case]
    sc = build_scenario(name, payload, {"t_end": T_END, **overrides})
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    for mix, c_units in MIXES.items():
        system = scenario_system(sc, fmus)
        swap = {u.name: c_fmus[u.fmu.stem] for u in system.units if u.name in c_units}
        system = scenario_system(sc, fmus, swap=swap)
        assert sorted(u.name for u in system.units if u.fmu.parent.name == "c") == sorted(c_units), mix
        result = simulate_fmus(sc, algorithm, system=system)
        assert len(result) == sc.n_steps + 1
        for col in COLUMNS:
            assert np.array_equal(result[col], direct[col]), (mix, col)


def bits(values) -> list:
    """The bit patterns of float ``values`` (``==`` on them tells -0.0 from 0.0 and compares NaNs)."""
    return np.asarray(values, dtype=float).view(np.uint64).tolist()


@pytest.fixture(scope="module")
def fmi3_fmus(c_fmus):
    from arm_app import build_fmi3

    return build_fmi3.ensure_built()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_payload_estimate_is_the_same_through_c_fmi3_and_pythonfmu_units(fmus, c_fmus, fmi3_fmus, algorithm):
    """exp2-estimation through all-FMI 2.0 C, all-FMI 3.0 C and all-pythonfmu units: the direct simulation to
    the bit, and the estimate ``m_load_hat`` (an output the direct simulation has not) the same in all three,
    the one each torque was computed with (Gauss-Seidel: the replay of the estimator over the direct run)."""
    from cosim.fmu import read_description
    from cosim.master import CoSimulation
    from arm_app.systems import RECORD
    from study.experiments import replay_payload_estimate

    sc = build_scenario("exp2-estimation", "mass", {"t_end": 1.5})
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    runs = {}
    for kind, swap in (("pythonfmu", None), ("c", c_fmus), ("fmi3", fmi3_fmus)):
        system = scenario_system(sc, fmus)
        if swap is not None:
            system = scenario_system(sc, fmus, swap={u.name: swap[u.fmu.stem] for u in system.units})
        versions = {read_description(u.fmu).fmiVersion for u in system.units}
        assert versions == ({"3.0"} if kind == "fmi3" else {"2.0"}), kind
        runs[kind] = CoSimulation(system, sc.h, algorithm, record=[*RECORD, "controller.m_load_hat"]).run(sc.t_end)
        assert len(runs[kind]) == sc.n_steps + 1
        for col in COLUMNS:
            assert bits(runs[kind][col]) == bits(direct[col]), (kind, col)
    m_hat = runs["pythonfmu"]["controller.m_load_hat"]
    assert bits(runs["c"]["controller.m_load_hat"]) == bits(runs["fmi3"]["controller.m_load_hat"]) == bits(m_hat)
    if algorithm == "gauss-seidel":
        assert bits(m_hat) == bits(replay_payload_estimate(sc, direct))
    assert m_hat[0] == 0.0 and abs(m_hat[-1] - 20.0) < 0.2          # it moved, to the payload


class Slave:
    """One FMPy instance of an FMU, initialised with ``params``; the messages it logged in ``log``."""

    DEFAULTS = {"noise_seed": 0, "q_noise": 0.0, "qd_noise": 0.0, "q_resolution": 0.0, "qd_resolution": 0.0,
                "grip": 1.0, "load_com[2]": 0.0, "load_inertia[1]": 0.0, "estimator": 1,
                "velocity_filter": 0.0, "limit_scaling": False, "estimate_com": False}

    def __init__(self, path, tmp, params: dict, name: str = "inst", init: bool = True):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(path))
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(path), unzipdir=str(tmp / f"{path.stem}_{name}"))
        self.log = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks())
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(params)
        if init:
            self.fmu.exitInitializationMode()

    def _callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)

        # Never fmpy.logging.addLoggerProxy: it stores the logger in ONE process-wide pointer that FMPy's
        # default callbacks (FMU2Slave.instantiate(), fmpy.ssp.simulate_ssp) then call, long after this
        # thunk is freed (a SIGSEGV in a later test). The glue's message is a format without arguments.
        def logger(_env, _name, status, _category, message):
            self.log.append((status, message.decode().replace("%%", "%")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._keep = cb
        return cb

    def set(self, values: dict):
        for k, v in values.items():
            {"String": self.fmu.setString, "Boolean": self.fmu.setBoolean, "Integer": self.fmu.setInteger,
             "Real": self.fmu.setReal}[self.types[k]]([self.vr[k]], [v])

    def real(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


H = 1e-3
OUT = {
    "TaskTrajectory": [f"{b}[{i}]" for b in ("p_ref", "v_ref", "a_ref") for i in (1, 2, 3)],
    "TaskSpaceController": [f"{b}[{i}]" for b in ("tau", "e", "u") for i in (1, 2, 3)],
    "JointPidController": [f"{b}[{i}]" for b in ("tau", "e", "q_ref") for i in (1, 2, 3)],
    "ArmPlant": [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)],
    "Planar2Plant": [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2)],
    "Planar2Controller": [f"{b}[{i}]" for b in ("tau", "e", "u") for i in (1, 2)],
    "Planar2Trajectory": [f"{b}[{i}]" for b in ("p_ref", "v_ref", "a_ref") for i in (1, 2)],
}
PARAMS = {  # a configuration with an internal state that moves
    "TaskTrajectory": {"scenario": 1},                      # exp1
    "TaskSpaceController": {"integral[1]": True, "integral[3]": True, "tau_max[2]": 300.0},
    "JointPidController": {"law": 1, "integral[2]": True, "integral[3]": True},
    "ArmPlant": {"m_load": 7.5, "load_model": 2},           # weight
    "Planar2Plant": {"m_load": 2.5, "substeps": 2},
    "Planar2Controller": {"integral[1]": True, "integral[2]": True, "K_I[2]": -40.0, "tau_max[2]": 25.0,
                          "nominal.m_load": 0.5},
    "Planar2Trajectory": {"scenario": 2, "lift.t_start": 0.1},          # the lift
}


def _inputs(name: str, n: int) -> dict:
    """Deterministic inputs at step ``n`` near a regular pose (a tracking error that makes z move)."""
    t = n * H
    if name == "ArmPlant":
        return {"tau[1]": 20.0 * np.sin(2.0 * t), "tau[2]": 380.0, "tau[3]": 90.0}
    if name == "Planar2Plant":
        return {"tau[1]": 50.0 + 20.0 * np.sin(2.0 * t), "tau[2]": 15.0}
    if name in ("TaskTrajectory", "Planar2Trajectory"):
        return {}
    if name == "Planar2Controller":        # about a regular pose of the planar arm, the reference near its tip
        return {"q[1]": 0.4 + 0.3 * np.sin(2.0 * t), "q[2]": 1.3 + 0.4 * np.cos(3.0 * t),
                "qd[1]": 0.6 * np.cos(2.0 * t), "qd[2]": -1.2 * np.sin(3.0 * t), "p_ref[1]": 0.4 + 0.05 * t,
                "p_ref[2]": 0.68, "v_ref[1]": 0.05, "a_ref[2]": 0.3 * np.sin(t)}
    q = (0.1 * np.sin(t), 0.9 + 0.05 * t, -1.4)
    ref = (0.85, 0.1 * t, 1.0 + 0.02 * np.cos(3.0 * t))
    return {**{f"q[{i + 1}]": float(v) for i, v in enumerate(q)}, **{f"qd[{i}]": 0.01 * i for i in (1, 2, 3)},
            **{f"p_ref[{i + 1}]": float(v) for i, v in enumerate(ref)}, "v_ref[3]": 0.1, "a_ref[3]": 0.5}


def _run(s: Slave, name: str, n0: int, steps: int) -> list:
    rows = []
    for n in range(n0, n0 + steps):
        s.set(_inputs(name, n))
        rows.append(s.real(OUT[name]))
        s.fmu.doStep(n * H, H)
    rows.append(s.real(OUT[name]))
    return rows


@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_each_c_units_fmu_state_round_trips_to_the_bit(c_fmus, tmp_path, name):
    s = Slave(c_fmus[name], tmp_path, PARAMS[name])
    _run(s, name, 0, 300)
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    first = _run(s, name, 300, 200)
    s.fmu.setFMUstate(state)
    again = _run(s, name, 300, 200)
    restored = s.fmu.deSerializeFMUstate(blob)
    s.fmu.setFMUstate(restored)
    third = _run(s, name, 300, 200)
    s.fmu.freeFMUstate(state)
    s.fmu.freeFMUstate(restored)
    other = Slave(c_fmus[name], tmp_path, {}, name="other")       # the state carries the parameters
    theirs = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(theirs)
    fourth = _run(other, name, 300, 200)
    other.fmu.freeFMUstate(theirs)
    s.free()
    other.free()
    assert first == again == third == fourth
    assert first[0] != first[-1]                  # the outputs move


ESTIMATING = {**PARAMS["TaskSpaceController"], "payload_estimation": True, "estimator_bandwidth": 20.0}
ESTIMATE_OUT = [*OUT["TaskSpaceController"], "m_load_hat"]


def _run_estimating(s: Slave, n0: int, steps: int, jacobi: bool = False, again: bool = False) -> list:
    """:func:`_run` of the estimating controller, the outputs with ``m_load_hat``; ``jacobi``: read before the
    inputs are set (the plant holds the torque of the previous inputs); ``again``: the outputs read a second time
    before ``doStep`` (ecos reads them after it sets the inputs; in Gauss-Seidel order, before), not kept."""
    rows = []
    for n in range(n0, n0 + steps):
        if jacobi:
            rows.append(s.real(ESTIMATE_OUT))
        elif again:
            s.real(ESTIMATE_OUT)
        s.set(_inputs("TaskSpaceController", n))
        if not jacobi:
            rows.append(s.real(ESTIMATE_OUT))
        elif again:
            s.real(ESTIMATE_OUT)
        s.fmu.doStep(n * H, H)
    rows.append(s.real(ESTIMATE_OUT))
    return rows


@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
def test_the_estimating_controllers_outputs_do_not_depend_on_how_often_they_are_read(fmus, c_fmus, tmp_path, jacobi):
    """FMI 2.0: the outputs after doStep are a function of the inputs set and the steps taken. Reading the
    outputs a second time each step (ecos's order: read, set, read, doStep) changes none of them, to the bit, in
    the pythonfmu and the C unit (the estimator once closed its sample with the torque read last)."""
    for kind, fmu in (("py", fmus["TaskSpaceController"]), ("c", c_fmus["TaskSpaceController"])):
        once, twice = (Slave(fmu, tmp_path, ESTIMATING, name=f"{kind}{k}") for k in (1, 2))
        rows = _run_estimating(once, 0, 300, jacobi)
        assert bits(rows) == bits(_run_estimating(twice, 0, 300, jacobi, again=True)), kind
        once.free()
        twice.free()
        m_hat = [row[-1] for row in rows]
        assert m_hat[0] == 0.0 and len(set(m_hat)) > 250             # the estimate moves at every step


@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
def test_the_c_estimating_controller_is_the_pythonfmu_one_and_its_state_round_trips_mid_estimation(
        fmus, c_fmus, tmp_path, jacobi):
    py = Slave(fmus["TaskSpaceController"], tmp_path, ESTIMATING, name="py")
    s = Slave(c_fmus["TaskSpaceController"], tmp_path, ESTIMATING)
    before = _run_estimating(s, 0, 300, jacobi)
    assert bits(before) == bits(_run_estimating(py, 0, 300, jacobi))
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    first = _run_estimating(s, 300, 200, jacobi)
    assert bits(first) == bits(_run_estimating(py, 300, 200, jacobi))    # the pythonfmu unit, not rolled back
    s.fmu.setFMUstate(state)
    again = _run_estimating(s, 300, 200, jacobi)
    s.fmu.freeFMUstate(state)
    other = Slave(c_fmus["TaskSpaceController"], tmp_path, {}, name="other")   # the state carries the parameters
    theirs = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(theirs)
    fourth = _run_estimating(other, 300, 200, jacobi)
    other.fmu.freeFMUstate(theirs)
    for unit in (s, py, other):
        unit.free()
    assert bits(first) == bits(again) == bits(fourth)
    m_hat = [row[-1] for row in before + first]
    assert m_hat[0] == 0.0 and len(set(m_hat)) > 400              # the estimate moves at every step


def _feed(unit, n0: int, steps: int) -> list:
    """Gauss-Seidel order through a :class:`cosim.fmu.FmuUnit` (FMI 2.0 or 3.0): set the inputs, read, step."""
    rows = []
    for n in range(n0, n0 + steps):
        unit.set(_inputs("TaskSpaceController", n))
        rows.append(unit.get(ESTIMATE_OUT))
        unit.step(n * H, H)
    return rows


def test_the_fmi3_estimating_controller_is_the_pythonfmu_one_and_its_state_round_trips(fmus, fmi3_fmus):
    from cosim.fmu import FmuUnit
    from cosim.fmu3 import Fmu3Unit

    units = {}
    for kind, path in (("fmi3", fmi3_fmus["TaskSpaceController"]), ("py", fmus["TaskSpaceController"])):
        units[kind] = FmuUnit(path, f"controller_{kind}")
        units[kind].initialize(0.0, 1.0, ESTIMATING)
    unit, py = units["fmi3"], units["py"]
    try:
        assert isinstance(unit, Fmu3Unit)
        assert bits(_feed(unit, 0, 300)) == bits(_feed(py, 0, 300))
        state = unit.get_state()
        blob = unit.serialize_state(state)
        first = _feed(unit, 300, 200)
        assert bits(first) == bits(_feed(py, 300, 200))
        unit.set_state(state)
        again = _feed(unit, 300, 200)
        restored = unit.deserialize_state(blob)
        unit.set_state(restored)
        third = _feed(unit, 300, 200)
        unit.free_state(state)
        unit.free_state(restored)
    finally:
        unit.close()
        py.close()
    assert bits(first) == bits(again) == bits(third)
    assert first[0][-1] != first[-1][-1]                  # the estimate moved meanwhile
    assert unit.errors() == []


DESCRIBED_UNITS = sorted(n for n in build_c.C_FMUS if n in build_c.DESCRIBED)


@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("name", [n for n in DESCRIBED_UNITS if n not in build_c.ARM_FMUS])
def test_a_described_arms_c_and_fmi3_units_give_the_bits_of_its_pythonfmu_unit(fmus, c_fmus, fmi3_fmus, name,
                                                                              jacobi):
    """The controller and the trajectory of a described arm (the plant: ``tests/test_described_plant.py``) through
    :class:`cosim.fmu.FmuUnit`: the FMI 2.0 C, the FMI 3.0 C and the pythonfmu FMU over 2000 steps, every output
    at every step the same bits; Jacobi order reads the outputs before the inputs are set."""
    from cosim.fmu import FmuUnit
    from cosim.fmu3 import Fmu3Unit

    runs = {}
    for kind, path in (("py", fmus[name]), ("c", c_fmus[name]), ("fmi3", fmi3_fmus[name])):
        unit = FmuUnit(path, f"{name}_{kind}")
        try:
            assert isinstance(unit, Fmu3Unit) == (kind == "fmi3")
            unit.initialize(0.0, 3.0, PARAMS[name])
            rows = []
            for n in range(2000):
                if jacobi:
                    rows.append(unit.get(OUT[name]))
                unit.set(_inputs(name, n))
                if not jacobi:
                    rows.append(unit.get(OUT[name]))
                unit.step(n * H, H)
            rows.append(unit.get(OUT[name]))
            assert unit.errors() == [], kind
        finally:
            unit.close()
        runs[kind] = rows
    values = bits(runs["py"])
    assert len(values) == 2001 and len(values[0]) == len(OUT[name])       # 12,006 values per kind
    differing = sum(x != y for kind in ("c", "fmi3") for a, b in zip(bits(runs[kind]), values) for x, y in zip(a, b))
    assert differing == 0
    assert bits(runs["c"]) == bits(runs["fmi3"]) == values
    assert len({tuple(row) for row in values}) > 1000                    # the outputs move


def _python_refusal(unit: str, values: dict) -> str:
    """The reason the Python unit's configuration refuses ``values`` (over the start values)."""
    from fmu_common.errors import InvalidParameterError
    from fmu_controller.parameters import CONTROLLER_TABLE, JOINT_CONTROLLER_TABLE, joint_gains_from
    from fmu_trajectory.parameters import TRAJECTORY_TABLE

    decl = build_c.declaration(unit)
    full = {v.name: decl.start[v.name] for v in decl.variables if v.causality == "parameter"}
    full.update(values)
    with pytest.raises(InvalidParameterError) as info:
        if unit in build_c.ARM_CONTROLLER_FMUS:
            from fmu_controller.parameters import described_controller_table
            from fmu_plant.chain import load_description

            described_controller_table(load_description(build_c.DESCRIBED[unit].arm)).config(full)
        elif unit in ("TaskTrajectory", *build_c.ARM_TRAJECTORY_FMUS):
            TRAJECTORY_TABLE.config(full)
        elif unit == "TaskSpaceController":
            CONTROLLER_TABLE.config(full)
        else:
            JOINT_CONTROLLER_TABLE.config(full, **joint_gains_from(full))
    return str(info.value)


REFUSED = {  # unit -> the configurations its Python core refuses that the declared bounds let through
    "TaskSpaceController": [{"K_I[2]": -1e9, "integral[2]": True}, {"m_load_hat0": 5.0, "m_load_hat_max": 2.0},
                            {"nominal.lc2": 2.0}, {"nominal.I2[1]": 10.0}, {"nominal.load_com[2]": 0.1},
                            {"nominal.load_inertia[1]": 1.0, "nominal.load_inertia_xz": 0.5},
                            # weights whose LQR gains leave the floats: no feedback, or an infinite one
                            {"dx_max[1]": 1e300}, {"dx_max[2]": 5e-324}, {"u_max[3]": 1e-200}],
    "JointPidController": [{"ct.kp[2]": 3.0}, {"law": 2, "kd[1]": 1.0},       # law 2: computed-torque
                           {"nominal.lc3": 5.0}, {"omega": 1e300}, {"zeta": 1e-320}],
    # the estimator is the paper arm's (3 joints): a chain's controller refuses it, the C unit with the same reason
    "Planar2Controller": [{"payload_estimation": True}, {"K_I[2]": -1e9, "integral[2]": True},
                          {"m_load_hat0": 5.0, "m_load_hat_max": 2.0},
                          {"nominal.com[2]": 2.0}, {"dx_max[1]": 1e300}, {"dx_max[2]": 5e-324}, {"u_max[2]": 1e-200}],
}
# ... and the values the Python core refuses that an exclusive bound refuses at once (fmi2SetReal)
REFUSED_AT_SET = {"TaskTrajectory": {"square.side": 0.0, "lift.t_acc": 0.0},
                  "TaskSpaceController": {"singular_tol": 1.0, "dx_max[1]": 0.0},
                  "JointPidController": {"omega": 0.0, "zeta": 0.0},
                  "Planar2Controller": {"singular_tol": 1.0, "dx_max[2]": 0.0, "tau_max[1]": 0.0},
                  "Planar2Trajectory": {"square.side": 0.0, "lift.t_acc": 0.0}}


def _normal(message: str) -> str:
    """``message`` with each number as ``#`` (the C unit writes numbers with %.17g, Python with repr)."""
    return re.sub(r"-?\d+(\.\d*)?(e[-+]?\d+)?", "#", message)


@pytest.mark.parametrize("unit, values", [(u, v) for u, cases in REFUSED.items() for v in cases],
                         ids=lambda x: x if isinstance(x, str) else ",".join(x))
def test_a_configuration_the_python_core_refuses_the_c_unit_refuses_with_the_same_reason(c_fmus, tmp_path, unit,
                                                                                        values):
    from fmpy.fmi1 import FMICallException

    reason = _python_refusal(unit, values)
    s = Slave(c_fmus[unit], tmp_path, values, init=False)
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        s.fmu.exitInitializationMode()
    s.fmu.freeInstance()
    shutil.rmtree(s.dir, ignore_errors=True)
    assert any(status == 3 and _normal(reason) in _normal(m) for status, m in s.log), (reason, s.log)


@pytest.mark.parametrize("unit, name", [(u, n) for u, values in REFUSED_AT_SET.items() for n in values])
def test_a_value_beyond_an_exclusive_bound_is_refused_when_set(c_fmus, tmp_path, unit, name):
    from fmpy.fmi1 import FMICallException

    value = REFUSED_AT_SET[unit][name]
    _python_refusal(unit, {name: value})               # the Python core refuses it too
    s = Slave(c_fmus[unit], tmp_path, {}, init=False)
    with pytest.raises(FMICallException, match="fmi2SetReal"):
        s.set({name: value})
    assert any(status == 3 and name in m for status, m in s.log), s.log
    s.fmu.exitInitializationMode()                      # nothing was set: the defaults are valid
    s.free()


# what the C units do not implement: a value other than the default is refused at exitInitializationMode with
# fmi2Error and a message naming it (never ignored); the pythonfmu unit implements it
UNIMPLEMENTED = [
    ("ArmPlant", {"noise_seed": 7}, "noise_seed = 7: the measurement noise is not implemented by the C ArmPlant"),
    ("ArmPlant", {"q_noise": 1e-4}, "q_noise = 0.0001: the measurement noise is not implemented by the C ArmPlant"),
    ("ArmPlant", {"qd_noise": 1e-3}, "qd_noise = 0.001: the measurement noise is not implemented"),
    ("ArmPlant", {"q_resolution": 0.5}, "q_resolution = 0.5: the measurement noise is not implemented"),
    ("ArmPlant", {"qd_resolution": 0.25}, "qd_resolution = 0.25: the measurement noise is not implemented"),
    ("ArmPlant", {"load_com[2]": 0.5}, "load_com[2] = 0.5: the payload's centre of mass must lie in the arm's plane"),
    ("ArmPlant", {"load_inertia[1]": 1.0}, "load_inertia = (1, 0, 0) with load_inertia_xz = 0 is not the inertia of "
     "a rigid body"),
    ("TaskSpaceController", {"estimator": 2}, "estimator = 2: the C TaskSpaceController implements only 1 "
     "(gradient)"),
    ("TaskSpaceController", {"velocity_filter": 50.0}, "velocity_filter = 50: the velocity filter is not implemented"),
    ("TaskSpaceController", {"limit_scaling": True}, "limit_scaling = true: the torque-limit scaling is not "
     "implemented by the C TaskSpaceController"),
    ("TaskSpaceController", {"estimate_com": True}, "estimate_com = true: the centre-of-mass estimate is not "
     "implemented"),
    ("Planar2Controller", {"estimator": 2}, "estimator = 2: the C Planar2Controller implements only 1 (gradient)"),
    ("Planar2Controller", {"velocity_filter": 50.0}, "velocity_filter = 50: the velocity filter is not implemented by "
     "the C Planar2Controller"),
    ("Planar2Controller", {"limit_scaling": True}, "limit_scaling = true: the torque-limit scaling is not "
     "implemented by the C Planar2Controller"),
    ("Planar2Controller", {"estimate_com": True}, "estimate_com = true: the centre-of-mass estimate is not "
     "implemented by the C Planar2Controller"),
]


@pytest.mark.parametrize("unit, values, reason", UNIMPLEMENTED, ids=lambda x: x if isinstance(x, str) else
                         ",".join(x) if isinstance(x, dict) else None)
def test_the_c_units_refuse_what_they_do_not_implement_naming_it(c_fmus, tmp_path, unit, values, reason):
    from fmpy.fmi1 import FMICallException

    s = Slave(c_fmus[unit], tmp_path, values, init=False)
    with pytest.raises(FMICallException, match="fmi2ExitInitializationMode"):
        s.fmu.exitInitializationMode()
    assert any(status == 3 and reason in m for status, m in s.log), (reason, s.log)
    s.set({k: Slave.DEFAULTS[k] for k in values})   # still in initialisation mode: the default goes on
    s.fmu.exitInitializationMode()
    s.free()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_pick_and_place_through_the_c_plant_gives_the_direct_simulation_to_the_bit(fmus, c_fmus, algorithm):
    """exp2-pick-place: the gripper opens at 0, closes on the resting payload at 0.5 s (a capture that conserves
    the momentum, fmu_plant.integration.capture traced into the C plant) and opens at 3 s, by timed events on the C
    plant's input; the controller (its IV estimator) stays the pythonfmu unit."""
    sc = build_scenario("exp2-pick-place", overrides={"t_end": 3.2})
    direct = simulate_direct(sc, delay=algorithm == "jacobi")
    system = scenario_system(sc, fmus, swap={"plant": c_fmus["ArmPlant"], "trajectory": c_fmus["TaskTrajectory"]})
    result = simulate_fmus(sc, algorithm, system=system)
    for col in COLUMNS:
        assert np.array_equal(result[col], direct[col]), col
    t = result["time"]
    # the capture slows the arm at once: the joint velocities jump at the pick, not at the place
    jump = np.abs(np.diff(result["plant.qd[2]"]))
    assert jump[np.searchsorted(t, 0.5)] > 10 * np.median(jump)


def test_a_c_plant_state_carries_the_gripper(c_fmus, tmp_path):
    s = Slave(c_fmus["ArmPlant"], tmp_path, {"m_load": 20.0})
    s.set({"grip": 0.0})
    s.fmu.doStep(0.0, H)                               # opened: the arm without its payload
    state = s.fmu.getFMUstate()
    s.set({"grip": 1.0})
    s.fmu.doStep(H, H)                                 # closed: the payload captured
    closed = s.real(OUT["ArmPlant"])
    s.fmu.setFMUstate(state)                           # back to open (the state holds the input grip = 0 too)
    s.fmu.doStep(H, H)
    opened = s.real(OUT["ArmPlant"])
    s.fmu.setFMUstate(state)
    s.set({"grip": 1.0})
    s.fmu.doStep(H, H)
    assert s.real(OUT["ArmPlant"]) == closed           # the capture again, from the restored open gripper
    assert opened != closed and opened[3:6] != closed[3:6]      # open, the arm without its payload moves otherwise
    s.fmu.freeFMUstate(state)
    s.free()


def test_a_slave_leaves_fmpys_default_logger_alone(c_fmus, tmp_path, capsys):
    """Messages of an FMU instantiated with FMPy's default callbacks (as ``fmpy.ssp.simulate_ssp`` does) reach
    FMPy's own printer, not the logger of a :class:`Slave` made before: that logger is freed with its Slave,
    and a call into it from a later test is a SIGSEGV."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    s = Slave(c_fmus["ArmPlant"], tmp_path, PARAMS["ArmPlant"])
    s.free()
    unzip = _extract(c_fmus["ArmPlant"], tmp_path)
    fmu = FMU2Slave(guid=s.md.guid, unzipDirectory=str(unzip), modelIdentifier=s.md.coSimulation.modelIdentifier,
                    instanceName="default")
    fmu.instantiate()
    capsys.readouterr()
    with pytest.raises(FMICallException, match="fmi2SetReal"):
        fmu.setReal([987654], [0.0])
    fmu.freeInstance()
    out = capsys.readouterr().out
    assert "[ERROR]" in out and "987654" in out, out
    assert not any("987654" in m for _, m in s.log), s.log


def _extract(path, tmp):
    from fmpy import extract

    return extract(str(path), unzipdir=str(tmp / "extracted"))
