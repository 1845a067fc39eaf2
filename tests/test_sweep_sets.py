"""A sweep's grid of labels, each label a set of ``--set`` overrides (``[vary.NAME] sets``): its cases, its
re-run command and the spec errors that name their key."""
import shlex

import pytest

from arm_app.sweep_spec import SpecError, expand_cases, rerun_command, spec_from_dict


def poses(**changes) -> dict:
    d = {"scenario": "exp2", "backend": "direct", "set": {"t_end": 0.5},
         "vary": {"pose": {"grid": ["exp2", "low"],
                           "sets": {"exp2": {}, "low": {"trajectory.lift.x0": 0.9, "trajectory.lift.z0": -0.3}}},
                  "controller": {"grid": ["task-space", "joint-pid"]}}}
    d.update(changes)
    return d


def test_each_label_sets_its_parameters_and_the_label_is_the_value():
    spec = spec_from_dict(poses())
    cases = expand_cases(spec)
    assert [dict(c.values) for c in cases] == [{"pose": p, "controller": c} for p in ("exp2", "low")
                                               for c in ("task-space", "joint-pid")]
    assert dict(cases[0].overrides) == {"t_end": 0.5, "controller": "task-space"}     # the empty set: a baseline
    assert dict(cases[3].overrides) == {"t_end": 0.5, "trajectory.lift.x0": 0.9, "trajectory.lift.z0": -0.3,
                                        "controller": "joint-pid"}
    words = shlex.split(rerun_command(spec, cases[3]))
    sets = [words[k + 1] for k, w in enumerate(words) if w == "--set"]
    assert sets == ["t_end=0.5", "trajectory.lift.x0=0.9", "trajectory.lift.z0=-0.3", "controller=joint-pid"]


@pytest.mark.parametrize("vary, message", [
    ({"grid": ["a", "b"], "sets": {"a": {}}}, r"vary\.pose\.sets: labels \['b'\] have no table, tables \[\] no "
                                              r"label in the grid"),
    ({"grid": ["a"], "sets": {"a": {}, "c": {}}}, r"labels \[\] have no table, tables \['c'\] no label"),
    ({"grid": [1.0, 2.0], "sets": {}}, r"vary\.pose: sets needs a grid of labels \(strings\), got grid \[1\.0, 2\.0\]"),
    ({"uniform": [0.0, 1.0], "sets": {}}, r"sets needs a grid of labels \(strings\), got uniform"),
    ({"grid": ["a"], "sets": {"a": 3}}, r"vary\.pose\.sets\.'a' must be a table NAME = value, got 3"),
    ({"grid": ["a"], "sets": ["a"]}, r"vary\.pose\.sets must be a table LABEL = \{ NAME = value, \.\.\. \}"),
    ({"grid": ["a", "a"], "sets": {"a": {}}}, r"vary\.pose\.grid: a label appears twice in \['a', 'a'\]"),
    ({"grid": ["a"], "sets": {"a": {"trajectory.lift.x0": [1]}}},
     r"vary\.pose\.sets\.'a'\.'trajectory\.lift\.x0' must be a number, a string or a boolean"),
    ({"grid": ["a"], "sets": {"a": {"plant.m_lod": 1.0}}}, r"vary\.pose: unknown parameter 'plant\.m_lod'"),
    ({"grid": ["a"], "sets": {"a": {}}, "scale": {"plant.m_load": 1.0}}, r"vary\.pose: give scale or sets, not both"),
])
def test_a_wrong_set_is_refused_naming_its_key(vary, message):
    with pytest.raises(SpecError, match=message):
        spec_from_dict(poses(vary={"pose": vary}))
