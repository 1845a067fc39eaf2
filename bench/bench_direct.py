"""Cost of the direct simulation per 1 ms step and its real-time factor (exp1, exp2), of one plant step
and of one evaluation of the task-space control law.

Run: ``make bench`` or ``python bench/bench_direct.py [--repeat N]``. Prints the least wall
and CPU time of ``N`` runs (on a shared machine the least is the figure that measures the
code; CPU time leaves out the time the process waited), then the cost of one RK4 step of the
arm in Python (:func:`fmu_plant.integration.rk4_step`) and compiled (:mod:`fmu_plant.kernel`), alone
and inside the plant core's ``step`` (torque check and saturation included), the plant core's ``tip``
(the tip's position and velocity, compiled by :func:`fmu_plant.kernel.tip_source` or in Python), and the same
for the control law (:func:`fmu_controller.law.control_law`, compiled by :mod:`fmu_controller.law_kernel`),
alone and inside the controller core's ``evaluate``. Nothing here is asserted.
"""
from __future__ import annotations

import argparse
import time
import timeit

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from fmu_controller.controller import control_law
from fmu_plant.kernel import compiled_step
from fmu_plant.plant import ArmPlantCore, rk4_step


def measure(name: str, payload: str, repeat: int) -> tuple[float, float, float, int]:
    """Least wall and CPU time of ``repeat`` runs, the simulated time and the number of steps."""
    sc = build_scenario(name, payload)
    wall = cpu = float("inf")
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        simulate_direct(sc)
        wall, cpu = min(wall, time.perf_counter() - w), min(cpu, time.process_time() - c)
    return wall, cpu, sc.t_end, sc.n_steps


def per_call(fn, repeat: int, number: int = 20000) -> float:
    """Least time of one call of ``fn()`` over ``repeat`` runs of ``number`` calls, us."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def plant_step_costs(repeat: int) -> list[tuple[str, float]]:
    """Per-call cost of one 1 ms plant step at exp2's start (held torque, one sub-step), each way it runs."""
    sc = build_scenario("exp2", "mass")
    core = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0)
    model, x, tau, h = core.dynamics, core.x, (20.0, 300.0, 40.0), sc.h
    rows = [("rk4_step (Python)", per_call(lambda: rk4_step(model, x, tau, h), repeat))]
    step = compiled_step().function
    if step is not None:
        rows.append(("compiled RK4 step", per_call(lambda: step(x, tau, h, 1, model.inertial, model.friction),
                                                   repeat)))

    def plant_step(kernel):
        core.kernel = kernel

        def once():
            core.x = x                        # every call from the same state
            core.step(tau, h)
        return per_call(once, repeat)

    rows.append(("ArmPlantCore.step, Python RK4", plant_step(None)))
    if step is not None:
        rows.append(("ArmPlantCore.step, compiled", plant_step(step)))
    return rows


def tip_costs(repeat: int) -> list[tuple[str, float]]:
    """Per-call cost of the plant core's ``tip`` in a moving state of exp2 (its start pose), each way it runs."""
    sc = build_scenario("exp2", "mass")
    core = ArmPlantCore(sc.plant, q0=sc.q0, qd0=(0.3, -0.2, 0.5))
    tip = core.tip_kernel
    core.tip_kernel = None
    rows = [("ArmPlantCore.tip, Python", per_call(core.tip, repeat))]
    if tip is not None:
        core.tip_kernel = tip
        rows.append(("ArmPlantCore.tip, compiled", per_call(core.tip, repeat)))
    return rows


def law_costs(repeat: int) -> list[tuple[str, float]]:
    """Per-call cost of one evaluation of exp2-integral's control law at its start pose (the reference at
    0.1 s, a small integral), each way it runs."""
    sc = build_scenario("exp2-integral", "mass")
    ctrl = sc.make_controller()
    core = ArmPlantCore(sc.plant, q0=sc.q0, qd0=sc.qd0)
    x, refs, m, cfg = core.x, sc.trajectory.evaluate(0.1), ctrl.model, ctrl.config
    ctrl.z = (1e-4, -2e-4, 3e-4)
    args = (x[:3], x[3:], *refs)
    rows = [("control_law (Python)", per_call(lambda: control_law(m, ctrl.gains, cfg.feedforward, cfg.singular_tol,
                                                                  cfg.tau_max, *args, ctrl.z), repeat))]
    law = ctrl.kernel
    if law is not None:
        rows.append(("compiled law arithmetic", per_call(lambda: law(*args, ctrl.z, ctrl.gain_values, m.geometry,
                                                                     m.inertial, m.friction), repeat)))
    ctrl.kernel = None
    rows.append(("evaluate, Python law", per_call(lambda: ctrl.evaluate(*args), repeat)))
    if law is not None:
        ctrl.kernel = law
        rows.append(("evaluate, compiled law", per_call(lambda: ctrl.evaluate(*args), repeat)))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=10, help="runs per scenario; the best is reported")
    args = ap.parse_args(argv)
    loaded = compiled_step()
    print(f"plant RK4 step: {'compiled, ' if loaded.function else 'Python; no compiled step: '}{loaded.origin}")
    print(f"{'scenario':<16}{'steps':>7}{'wall [s]':>10}{'us/step':>10}{'CPU us/step':>13}{'x real time':>13}")
    for name, payload in (("exp1", "mass"), ("exp2", "mass"), ("exp2-integral", "mass")):
        wall, cpu, t_end, n = measure(name, payload, args.repeat)
        print(f"{name:<16}{n:>7}{wall:>10.3f}{wall / n * 1e6:>10.1f}{cpu / n * 1e6:>13.1f}{t_end / wall:>13.1f}")
    print("\none plant step of 1 ms (exp2's start pose, one sub-step), and the tip (least of the runs):")
    for what, us in plant_step_costs(args.repeat):
        print(f"  {what:<32}{us:>8.2f} us/call")
    for what, us in tip_costs(args.repeat):
        print(f"  {what:<32}{us:>8.2f} us/call")
    print("\none evaluation of the task-space control law (exp2-integral's start pose; least of the runs):")
    for what, us in law_costs(args.repeat):
        print(f"  {what:<32}{us:>8.2f} us/call")


if __name__ == "__main__":
    main()
