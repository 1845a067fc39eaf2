"""The planar two-link arm's closed loop of its three FMUs (Planar2Trajectory, Planar2Plant, Planar2Controller) in the
co-simulation master, Gauss-Seidel, equal to 0.0 to the direct loop of the three cores with the same step: the
pythonfmu FMUs, the C FMUs (FMI 2.0) and the FMI 3.0 C FMUs."""
import pytest

from fmu_controller.parameters import described_controller_table
from fmu_plant.chain import ChainModel, load_description
from fmu_plant.plant import ArmPlantCore
from fmu_plant.plant_slave import described_unit
from fmu_trajectory.parameters import TRAJECTORY_TABLE

H = 1e-3
T_END = 2.0
ARM = load_description("planar2")
Q0 = (-0.2, 1.6)
TIP = tuple(float(x) for x in ChainModel(ARM).tip_position(Q0))
PLANT = {"q0[1]": Q0[0], "q0[2]": Q0[1], "substeps": 2}
CONTROLLER = {"integral[1]": True, "integral[2]": True, "dx_max[1]": 0.005}
TRAJECTORY = {"scenario": 2, "lift.x0": TIP[0], "lift.z0": TIP[1], "lift.accel": 0.5, "lift.t_acc": 0.4,
              "lift.t_cruise": 0.5, "lift.t_start": 0.2}
AXES = tuple("xyz".index(a) for a in ARM.task)


def direct() -> dict:
    """The loop of the cores, Gauss-Seidel: at each point the plant's and the trajectory's outputs, the
    controller's at them; then the plant steps with that torque and the controller integrates its error."""
    plant_cfg = described_unit("planar2").table.config({**described_unit("planar2").start, **PLANT})
    plant = ArmPlantCore(plant_cfg.arm.description(), q0=plant_cfg.q0, qd0=plant_cfg.qd0,
                         substeps=plant_cfg.substeps, sensor=plant_cfg.sensor())
    table = described_controller_table(ARM)
    from fmu_controller.controller import TaskSpaceControllerCore

    ctrl = TaskSpaceControllerCore(table.config({**table.values(), **CONTROLLER}).controller)
    ref = TRAJECTORY_TABLE.config({**TRAJECTORY_TABLE.values(), **TRAJECTORY}).reference
    rows = {k: [] for k in ("q", "p", "tau", "e", "u")}
    for k in range(int(round(T_END / H)) + 1):
        x = plant.measured(k)
        q, qd = x[:2], x[2:]
        p_ref, v_ref, a_ref = (tuple(c[i] for i in AXES) for c in ref.evaluate(k * H))
        out = ctrl.output(q, qd, p_ref, v_ref, a_ref)
        for name, v in (("q", q), ("p", plant.tip()[0]), ("tau", out.tau), ("e", out.e), ("u", out.u)):
            rows[name].append(tuple(v))
        plant.grip(1.0)
        plant.step(out.tau, H)
        ctrl.advance(H)
    return rows


NAMES = ["Planar2Plant", "Planar2Controller", "Planar2Trajectory"]


@pytest.fixture(scope="module")
def kinds():
    """The three FMUs in each kind: pythonfmu, C (FMI 2.0), FMI 3.0 C."""
    from arm_app import build_c, build_fmi3
    from arm_app.build import ensure_built

    out = {"pythonfmu": ensure_built(names=NAMES), "c": build_c.ensure_built(names=NAMES),
           "fmi3": build_fmi3.ensure_built(names=NAMES)}
    assert all(sorted(built) == sorted(NAMES) for built in out.values())
    return out


@pytest.mark.parametrize("kind, executor", [("pythonfmu", "auto"), ("pythonfmu", "python"), ("c", "auto"),
                                            ("fmi3", "auto")])
def test_the_planar_loop_of_fmus_is_the_loop_of_the_cores(kinds, kind, executor):
    from cosim.fmu import read_description
    from cosim.master import Connection, CoSimulation, System, Unit

    fmus = kinds[kind]
    assert {read_description(p).fmiVersion for p in fmus.values()} == {"3.0" if kind == "fmi3" else "2.0"}

    units = (Unit("trajectory", fmus["Planar2Trajectory"], TRAJECTORY),
             Unit("plant", fmus["Planar2Plant"], PLANT), Unit("controller", fmus["Planar2Controller"], CONTROLLER))
    n, m = ARM.n, ARM.m
    connections = (
        *(Connection("plant", f"{v}[{i}]", "controller", f"{v}[{i}]") for v in ("q", "qd") for i in range(1, n + 1)),
        *(Connection("trajectory", f"{v}[{i}]", "controller", f"{v}[{i}]") for v in ("p_ref", "v_ref", "a_ref")
          for i in range(1, m + 1)),
        *(Connection("controller", f"tau[{i}]", "plant", f"tau[{i}]") for i in range(1, n + 1)))
    columns = {"q": ("plant", "q", n), "p": ("plant", "p", m), "tau": ("controller", "tau", n),
               "e": ("controller", "e", m), "u": ("controller", "u", m)}
    record = [f"{u}.{v}[{i}]" for u, v, size in columns.values() for i in range(1, size + 1)]
    sim = CoSimulation(System(units, connections), H, algorithm="gauss-seidel", record=record,
                       executor=executor)
    result = sim.run(T_END)
    want = direct()
    worst = 0.0
    for key, (u, v, size) in columns.items():
        got = list(zip(*(result[f"{u}.{v}[{i}]"].tolist() for i in range(1, size + 1))))
        assert len(got) == len(want[key])
        worst = max(worst, *(abs(a - b) for r, s in zip(got, want[key]) for a, b in zip(r, s)))
        assert got == want[key], key
    print(f"largest difference master - cores over {len(want['q'])} points ({kind}, {sim.executed_by}): {worst}")
    assert worst == 0.0
    # the loop tracks the lift: the tip rises and the error stays small
    assert want["p"][-1][1] - want["p"][0][1] > 0.1
    assert max(abs(e) for r in want["e"] for e in r) < 0.01


def test_the_planar_fmus_with_their_start_values_alone_track_the_arms_lift(fmus):
    """No parameter set: the plant starts at the description's pose, the trajectory lifts from its tip, and the
    controller (no integral action by default) tracks it."""
    from cosim.master import Connection, CoSimulation, System, Unit

    units = (Unit("trajectory", fmus["Planar2Trajectory"], {}), Unit("plant", fmus["Planar2Plant"], {}),
             Unit("controller", fmus["Planar2Controller"], {}))
    n, m = ARM.n, ARM.m
    connections = (
        *(Connection("plant", f"{v}[{i}]", "controller", f"{v}[{i}]") for v in ("q", "qd") for i in range(1, n + 1)),
        *(Connection("trajectory", f"{v}[{i}]", "controller", f"{v}[{i}]") for v in ("p_ref", "v_ref", "a_ref")
          for i in range(1, m + 1)),
        *(Connection("controller", f"tau[{i}]", "plant", f"tau[{i}]") for i in range(1, n + 1)))
    record = [f"{u}.{v}[{i}]" for u, v in (("plant", "p"), ("trajectory", "p_ref")) for i in range(1, m + 1)]
    r = CoSimulation(System(units, connections), H, record=record).run(T_END)
    start = tuple(float(x) for x in ChainModel(ARM).tip_position(ARM.start))
    assert (r["plant.p[1]"][0], r["plant.p[2]"][0]) == start
    assert r["plant.p[2]"][-1] - r["plant.p[2]"][0] == pytest.approx(0.18, abs=1e-5)
    worst = max(float(abs(r[f"plant.p[{i}]"] - r[f"trajectory.p_ref[{i}]"]).max()) for i in range(1, m + 1))
    print(f"largest tip error of the planar FMUs with their start values: {worst:.3g} m")
    assert worst < 5e-5
