"""The exported SSP files run unchanged in libcosim (libcosimpy) and ecos (ecospy's Python API), exp2-pick-place's
gripper events too (the file's signal source unit).

Both are Jacobi masters: they must agree with our ``jacobi`` run to 1e-9 m in the tip
position, read through their own API getters at every step (their CSV files have 6 digits).
Locally a missing package skips with the reason; under CI=true it fails.
"""
from dataclasses import replace

import numpy as np
import pytest

from conftest import require as need
from arm_app.scenarios import build_scenario
from arm_app.systems import export_ssp, simulate_fmus

pytestmark = pytest.mark.native

SCENARIOS = [("exp1", "mass"), ("exp2", "mass"), ("exp2-integral", "weight"), ("exp2-estimation", "mass"),
             ("planar2-lift", "mass")]


def tip(sc) -> list[str]:
    """The plant's tip position, one variable per task axis of the scenario's arm."""
    return [f"p[{i}]" for i in range(1, len(sc.task) + 1)]


def our_tip(sc):
    r = simulate_fmus(sc, "jacobi")
    return np.column_stack([r[f"plant.{v}"] for v in tip(sc)])


def run_libcosim(ssp, sc):
    need("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(sc.h * 1e9)))   # nanoseconds
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    plant = ex.slave_index_from_instance_name("plant")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    vrs = [refs[v] for v in tip(sc)]
    pts = []
    for _ in range(sc.n_steps):
        assert ex.step()
        pts.append(obs.last_real_values(plant, vrs))
    return np.array(pts)


def run_ecos(ssp, sc):
    need("ecospy")
    from ecospy.EcosSimulation import EcosSimulation

    sim = EcosSimulation(step_size=sc.h, ssp_path=str(ssp))
    try:
        sim.init(parameter_set="scenario")
        pts = [[sim.get_real(f"plant::{v}") for v in tip(sc)]]
        for _ in range(sc.n_steps):
            sim.step()
            pts.append([sim.get_real(f"plant::{v}") for v in tip(sc)])
        return np.array(pts)
    finally:
        sim.terminate()
        sim.free()


@pytest.mark.parametrize("name, payload", SCENARIOS)
def test_libcosim_runs_the_ssp_and_agrees_with_our_jacobi_master(fmus, tmp_path, name, payload):
    sc = build_scenario(name, payload)
    ssp = export_ssp(sc, tmp_path / f"{name}.ssp", fmus)
    theirs = run_libcosim(ssp, sc)            # values after steps 1..N
    ours = our_tip(sc)[1:]
    assert theirs.shape == ours.shape
    assert np.abs(theirs - ours).max() <= 1e-9


@pytest.mark.parametrize("name, payload", SCENARIOS)
def test_ecos_runs_the_ssp_and_agrees_with_our_jacobi_master(fmus, tmp_path, name, payload):
    sc = build_scenario(name, payload)
    ssp = export_ssp(sc, tmp_path / f"{name}.ssp", fmus)
    theirs = run_ecos(ssp, sc)                # values at t0 and after steps 1..N
    ours = our_tip(sc)
    assert theirs.shape == ours.shape
    assert np.abs(theirs - ours).max() <= 1e-9


def pick_place(estimation: bool = True):
    sc = build_scenario("exp2-pick-place")
    return sc if estimation else replace(sc, controller=replace(sc.controller, payload_estimation=False))


def test_libcosim_runs_the_pick_and_place_events_as_our_jacobi_master(fmus, tmp_path):
    sc = pick_place()
    theirs = run_libcosim(export_ssp(sc, tmp_path / "pick.ssp", fmus), sc)
    assert np.abs(theirs - our_tip(sc)[1:]).max() <= 1e-9


@pytest.mark.parametrize("estimation", [True, False], ids=["estimating", "not estimating"])
def test_ecos_runs_the_pick_and_place_events_as_our_jacobi_master(fmus, tmp_path, estimation):
    """With and without the online payload estimate (ecos reads the controller's outputs again after it sets the
    inputs: the estimate must not depend on that)."""
    sc = pick_place(estimation)
    theirs = run_ecos(export_ssp(sc, tmp_path / "pick.ssp", fmus), sc)
    ours = our_tip(sc)
    without = simulate_fmus(sc, "jacobi", events=[])
    assert np.abs(np.column_stack([without[f"plant.{v}"] for v in tip(sc)]) - ours).max() > 0.03     # the events act
    assert np.abs(theirs - ours).max() <= 1e-9
