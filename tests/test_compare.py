"""The comparison with the joint-space baselines: its numbers, the sweep, Fig. 6's point."""
from pathlib import Path

import numpy as np

from study.compare import (INERTIA_ERRORS, PAYLOADS, comparison_markdown, robustness_case, run_comparison,
                           straight_line_vs_joint_interpolation, sweep)
from study.docgen import generated_block
from cosim.scenarios import CONTROLLERS

DOC = Path(__file__).resolve().parents[1] / "docs" / "comparison.md"


def test_comparison_doc_is_current_and_the_sweep_runs_in_parallel():
    cases = sweep(workers=2, progress=False)
    assert len(cases) == len(CONTROLLERS) * len(PAYLOADS) * len(INERTIA_ERRORS) == 75
    # the parallel results equal a case computed here
    one = robustness_case(("joint-pid", 15.0, 0.15))
    assert next(c for c in cases if c[:3] == one[:3]) == one
    expected = comparison_markdown(run_comparison(), cases).strip()
    assert generated_block(DOC) == expected, "docs/comparison.md is stale: run `make docs`"


def test_joint_interpolation_leaves_the_straight_line():
    s, straight, joint = straight_line_vs_joint_interpolation()
    np.testing.assert_allclose(joint[[0, -1]], straight[[0, -1]], atol=1e-12)   # same end points
    gap = np.linalg.norm(joint - straight, axis=1)
    assert 0.15 < gap.max() < 0.16 and s[gap.argmax()] == 0.5
    assert np.allclose(straight[:, 0], 0.8) and not np.allclose(joint[:, 0], 0.8)
