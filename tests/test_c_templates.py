"""The C units' ``model.c`` templates: one per kind of unit for every arm, sized by the unit's declared variables
and refusing variables that do not fit the arm's traced functions."""
import re

import pytest

from arm_app import build_c
from fmu_controller import cmodel as controller
from fmu_controller.controller import ESTIMATION_NEEDS_ARM
from fmu_controller.controller_slave import described_controller
from fmu_plant import cmodel as plant


def _index(name: str) -> dict:
    return {v.name: v.index for v in build_c.unit_model(name)[2]}


def test_the_plant_template_has_no_literal_size():
    """Every count, offset and array size of the plant's template is a placeholder filled from the model."""
    assert set(re.findall(r"(?<![\w.%@])\d+(?![\w.])", plant._TEMPLATE)) <= {"0", "1"}    # a status, a first index


@pytest.mark.parametrize("name, arm, n, m", [("ArmPlant", plant.paper_arm, 3, 3),
                                             ("Planar2Plant", lambda: plant.described_arm("planar2"), 2, 2)])
def test_each_plant_is_sized_by_its_declared_variables(name, arm, n, m):
    text = plant.plant_model_c(_index(name), arm())
    assert f"const size_t model_n_state = {2 * n + 1};" in text
    assert f"const double tau[{n}] = {{" in text and f"double pv[{2 * m}];" in text
    assert len(re.findall(r"^    r\[R_P_\d\] = pv\[\d\];$", text, re.M)) == m


def test_a_plant_whose_variables_do_not_fit_its_traced_functions_is_refused():
    index = _index("ArmPlant")
    del index["tau[3]"]
    with pytest.raises(ValueError, match=r"do not fit its variables: 2 joints, 3 task axes"):
        plant.plant_model_c(index, plant.paper_arm())


def test_a_controller_whose_variables_do_not_fit_its_traced_law_is_refused():
    ref = controller._refs(described_controller("planar2").VARIABLES, _index("Planar2Controller"))
    arm = controller.described_task_space("planar2", ref)
    del ref["p_ref[2]"]
    with pytest.raises(ValueError, match=r"has 2 joints and 2 task axes, its variables 2 and 1"):
        controller.task_space_c(ref, arm)


def test_only_the_paper_arms_controller_has_the_payload_estimator():
    paper = controller.task_space_model_c(_index("TaskSpaceController"))
    chain = controller.described_model_c(_index("Planar2Controller"), "planar2")
    assert "tsc_estimate(" in paper and "#define N_STATE (M + 14)" in paper
    assert "estimate(" not in chain and "#define N_STATE M " in chain
    refusal = ESTIMATION_NEEDS_ARM.replace("\\", "\\\\").replace('"', '\\"')
    assert refusal in chain and refusal not in paper
