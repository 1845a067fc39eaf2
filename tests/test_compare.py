"""The comparison with the joint-space baselines: its numbers, the sweeps behind them, Fig. 6's point.

``docs/comparison.md`` is checked number by number: the text between the numbers
must be the same, and each number must agree with a fresh computation to one
unit of its last printed digit.
"""
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from doccheck import assert_same_numbers

from study.analysis import deviation
from study.compare import (
    INERTIA_ERRORS,
    MC_SAMPLES,
    MC_SEED,
    PAYLOADS,
    grid_markdown,
    grid_spec,
    monte_carlo_spec,
    results_markdown,
    robustness_grid,
    run_comparison,
    straight_line_vs_joint_interpolation,
)
from arm_app.direct import simulate_direct
from study.docgen import generated_block
from arm_app.scenarios import CONTROLLERS, build_scenario
from arm_app.sweep import open_client
from arm_app.sweep_spec import expand_cases
from arm_app.sweep_worker import direct_backend

pytestmark = [pytest.mark.slow, pytest.mark.docs]

DOC = Path(__file__).resolve().parents[1] / "docs" / "comparison.md"


@pytest.fixture(scope="module")
def client():
    with open_client(workers=2) as c:
        yield c


def section(title: str) -> str:
    """The part of the generated block under the heading that starts with ``### title``."""
    parts = re.split(r"(?m)^### ", generated_block(DOC))
    return "### " + next(p for p in parts if p.startswith(title)).strip()


def test_the_scenario_table_is_current():
    assert_same_numbers(section("exp1 and exp2"), results_markdown(run_comparison()), "docs/comparison.md")


def test_the_robustness_grid_runs_on_the_cluster_and_is_current(client):
    table = robustness_grid(client)
    rows = table.to_pylist()
    assert len(rows) == len(CONTROLLERS) * len(PAYLOADS) * len(INERTIA_ERRORS) == 100
    assert sorted(r["case"] for r in rows) == list(range(100)) and not any(r["failed"] for r in rows)
    # issue 12: the task-space controller with the payload estimate has the smallest worst case of the
    # four (107 mm, against 138 mm for the joint PID), and it never goes unstable: it ends on the reference
    worst = {k: max(r["max_dev_norm"] for r in rows if r["controller"] == k) for k in CONTROLLERS}
    assert min(worst, key=worst.get) == "task-space-estimation"
    assert abs(worst["task-space-estimation"] - 0.107) < 1e-3 and abs(worst["joint-pid"] - 0.138) < 1e-3
    estimating = [r for r in rows if r["controller"] == "task-space-estimation"]
    assert max(np.hypot(np.hypot(r["final_dev_x"], r["final_dev_y"]), r["final_dev_z"]) for r in estimating) < 0.05
    # one case computed here, with the nominal links scaled directly: the sweep's overrides are the same model
    base = build_scenario("exp2-integral", "mass", {"controller": "joint-pid", "plant.m_load": 15.0})
    n = base.controller.nominal
    s = 1.0 + 0.15
    sc = replace(base, controller=replace(base.controller, nominal=replace(
        n, m2=n.m2 * s, m3=n.m3 * s, I2=tuple(v * s for v in n.I2), I3=tuple(v * s for v in n.I3))))
    r = simulate_direct(sc)
    dev = np.linalg.norm(deviation(r), axis=1)
    one = next(x for x in rows if (x["controller"], x["plant.m_load"], x["inertia_error"]) == ("joint-pid", 15.0, 0.15))
    assert one["max_dev_norm"] == float(dev.max()) and one["late_dev_norm"] == float(dev[r["time"] >= 3.0].max())
    # a task-space case ran in a batch (arm_app.batch): the same as the direct simulation to 1e-12 m
    batched = next(x for x in rows if (x["controller"], x["plant.m_load"], x["inertia_error"]) ==
                   ("task-space", 22.5, -0.15))
    overrides = dict(expand_cases(grid_spec())[batched["case"]].overrides)
    r = simulate_direct(build_scenario("exp2-integral", "mass", overrides))
    assert batched["max_dev_norm"] == pytest.approx(np.linalg.norm(deviation(r), axis=1).max(), abs=1e-12)
    assert_same_numbers(section("Robustness"), grid_markdown(table), "docs/comparison.md")


def test_the_monte_carlo_matches_its_spec_and_its_worst_cases_rerun():
    text = section("Monte Carlo")
    assert f"{MC_SAMPLES} draws per controller, seed {MC_SEED}" in text
    spec = monte_carlo_spec()
    cases = expand_cases(spec)
    assert len(cases) == len(CONTROLLERS) * MC_SAMPLES
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| ") and "controller" not in line]
    assert [r[0].strip() for r in rows] == list(CONTROLLERS)
    for cells in rows:
        kind, n_cases, _, median, q90, worst = (c.strip() for c in cells[:6])
        assert int(n_cases) == MC_SAMPLES and float(median) <= float(q90) <= float(worst)
        index, m_load, err = (c.strip() for c in cells[8].split("/"))
        case = cases[int(index)]
        values = dict(case.values)
        assert values["controller"] == kind
        assert f"{values['plant.m_load']:.2f}" == m_load and f"{values['inertia_error']:+.3f}" == err
        (res,) = direct_backend(spec, [case], None)                     # the worst case, run alone here
        assert abs(res.metrics.max_dev_norm * 1e3 - float(worst)) <= 0.1 + 1e-9


def test_joint_interpolation_leaves_the_straight_line():
    s, straight, joint = straight_line_vs_joint_interpolation()
    np.testing.assert_allclose(joint[[0, -1]], straight[[0, -1]], atol=1e-12)   # same end points
    gap = np.linalg.norm(joint - straight, axis=1)
    assert 0.15 < gap.max() < 0.16 and s[gap.argmax()] == 0.5
    assert np.allclose(straight[:, 0], 0.8) and not np.allclose(joint[:, 0], 0.8)


@pytest.fixture(scope="module")
def end_pose_rows(client):
    """A part of the end-pose grid (two poses, links modelled 30 % too light, every controller) run through
    the sweep engine."""
    from study.end_poses import spec, table

    sweep = spec(poses=("exp2", "low reach"), models=("links -30 %",))
    assert sweep.n_cases == 8 and [p.name for p in sweep.parameters] == ["pose", "model", "law"]
    return sweep, table(client=client, sweep=sweep)


def test_the_end_pose_sweep_has_the_numbers_of_a_direct_run_of_each_case_and_of_the_doc(end_pose_rows):
    """Each case of the sweep equals the direct simulation of its overrides (the study's own loop, before it ran
    on the sweep engine: the peak and end of sqrt(dx² + dy² + dz²)) to the bit, and its lines are the table in
    docs/comparison.md."""
    from arm_app.sweep_spec import expand_cases
    from study.end_poses import CONTROLLERS as CONTROLLERS_OF_STUDY
    from study.end_poses import END_POSES, _nominal, markdown

    sweep, rows = end_pose_rows
    cases = expand_cases(sweep)
    for c in cases[::3]:                                     # three of the eight, each run alone here
        r = simulate_direct(build_scenario("exp2", "mass", dict(c.overrides)))
        e = np.sqrt(sum((r[f"plant.p[{i}]"] - r[f"trajectory.p_ref[{i}]"]) ** 2 for i in (1, 2, 3)))
        got = rows[tuple(v for _, v in c.values)]
        assert got["peak_mm"] == float(e.max() * 1e3) and got["end_mm"] == float(e[-1] * 1e3), c.values
    x0, y0, z0 = END_POSES["low reach"]
    # what the study's loop set for this case: the pose, the nominal links 30 % light, the gradient estimate
    assert dict(cases[4].values) == {"pose": "low reach", "model": "links -30 %", "law": "estimate (gradient)"}
    assert dict(cases[4].overrides) == {"plant.m_load": 20.0, "trajectory.lift.x0": x0, "trajectory.lift.y0": y0,
                                        "trajectory.lift.z0": z0, **_nominal({"m": 0.7}),
                                        **CONTROLLERS_OF_STUDY["estimate (gradient)"]}
    assert dict(cases[4].overrides)["controller.nominal.m2"] == 25.0 * 0.7
    doc = DOC.read_text()
    for line in markdown(rows).splitlines():
        assert line in doc, line


def test_the_near_zero_final_error_is_a_property_of_exp2s_end_pose(end_pose_rows):
    """With the links modelled 30 % too light, the estimate makes the final error vanish at exp2's end pose
    (a tip mass and the links' gravity error push the same way there) but not at another; integral action
    on every axis removes what is left."""
    _, rows = end_pose_rows
    assert rows["exp2", "links -30 %", "estimate (iv)"]["end_mm"] < 1e-3
    assert rows["low reach", "links -30 %", "estimate (iv)"]["end_mm"] > 5.0
    assert rows["low reach", "links -30 %", "estimate (iv) + K_I rule"]["end_mm"] < 0.2
