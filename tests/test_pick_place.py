"""Pick and place: the plant's gripper input, its capture of a resting payload, and the scenario through the
FMUs (timed events on the gripper, both algorithms) with the estimate following each change."""
from dataclasses import replace

import numpy as np
import pytest

from fmu_plant.arm import ArmParams
from fmu_plant.plant import ArmPlantCore
from study.pick_place import ALGORITHMS, grip_at, grip_events, metrics, pick_place_scenario, run_fmus, same_as_direct


def test_closing_on_a_resting_payload_conserves_momentum_and_opening_keeps_the_velocity():
    core = ArmPlantCore(ArmParams(m_load=20.0), q0=(0.3, 0.6, -1.7), qd0=(0.4, -0.5, 0.9))
    core.grip(0.0)
    assert core.closed == 0.0 and core.x[3:] == (0.4, -0.5, 0.9)          # opening: the velocity stays
    before = core.empty.mass_matrix(core.x[:3]) @ np.array(core.x[3:])
    core.grip(1.0)
    after = core.model.mass_matrix(core.x[:3]) @ np.array(core.x[3:])
    np.testing.assert_allclose(after, before, rtol=1e-14, atol=1e-12)     # M_loaded qd+ = M_empty qd-
    assert core.closed == 1.0 and abs(core.x[4]) < 0.5
    x = core.x
    core.grip(1.0)                                                        # closed again: nothing happens
    assert core.x == x


def test_open_gripper_integrates_the_arm_without_the_payload():
    loaded = ArmPlantCore(ArmParams(m_load=20.0), q0=(0.0, 0.6, -1.7))
    empty = ArmPlantCore(ArmParams(m_load=0.0), q0=(0.0, 0.6, -1.7))
    loaded.grip(0.0)
    for _ in range(10):
        loaded.step((0.0, 200.0, 50.0), 1e-3)
        empty.step((0.0, 200.0, 50.0), 1e-3)
    assert loaded.x == empty.x


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_pick_and_place_through_the_fmus(fmus, algorithm):
    """The gripper closes at 0.5 s during the lift and opens at 3 s at rest (timed events on plant.grip): the
    estimate is within 1 % of 20 kg (0.2 kg of 0 after the place) within 0.5 s (in Jacobi the pick's within 1.6 s:
    1.588 s, the estimator's torque is the controller's command of the step, not the delayed one the plant held,
    and they differ while the arm accelerates), the tip error stays within 50 mm and is below 1 mm from 1 s after
    each change; each algorithm's FMU run is the direct simulation (with the one-step delay for Jacobi) to the bit
    on every column."""
    sc = pick_place_scenario()
    assert grip_events(sc) == [(0.0, 0.0), (0.5, 1.0), (3.0, 0.0)]
    run = run_fmus(sc, algorithm, fmus)
    assert same_as_direct(sc, run, algorithm) == []
    assert not np.array_equal(run["controller.m_load_hat"], np.zeros(sc.n_steps + 1))
    ev = metrics(sc, run)["events"]
    assert [e["grip"] for e in ev] == [1.0, 0.0]
    settle = [1.6 if algorithm == "jacobi" else 0.5, 0.5]                  # s: the pick, the place
    for e, most in zip(ev, settle):
        assert e["m_settle_s"] <= most and e["e_max_0.5s_mm"] < 50.0 and e["e_max_after_1s_mm"] < 1.0, e


def test_the_grip_command_in_force_follows_the_events():
    sc = pick_place_scenario({"t_end": 4.0})
    t = np.array([0.0, 0.499, 0.5, 2.999, 3.0, 4.0])
    assert grip_at(sc, t).tolist() == [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]
    assert grip_at(replace(sc, events=()), t).tolist() == [1.0] * 6      # the FMU's start value: closed


def test_the_figure_is_made_by_a_command(tmp_path, fmus, capsys):
    pytest.importorskip("matplotlib")
    from study.pick_place import main

    assert main(["--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("the FMU run equals the direct simulation to the bit on every column: True") == 2
    assert (tmp_path / "pick_place.png").stat().st_size > 10_000
