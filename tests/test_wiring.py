"""The arm's wiring derived from the units' declared variables: the paper arm's connections and columns exactly as
written out before, a 2-joint / 2-axis loop from the planar arm's plant, the problems named, and the ``--set``
names with indices of any number of digits."""
import numpy as np
import pytest

from cosim.fmu import read_description
from fmu_common.params import vec
from fmu_controller.controller_slave import INPUTS, TASK_SPACE_VARIABLES
from fmu_plant.plant_slave import described_plant
from fmu_trajectory.trajectory_fmi import TRAJECTORY_VARIABLES

from arm_app.scenarios import InvalidParameterError, build_scenario, parse_name
from arm_app.wiring import COLUMNS, COMPONENTS, WiringError, columns, deviation, loop_connections, vectors

# the paper arm's closed loop as it was written out by hand (3 joints, 3 task axes)
PAPER_CONNECTIONS = [c for i in (1, 2, 3) for c in (
    ("plant", f"q[{i}]", "controller", f"q[{i}]"), ("plant", f"qd[{i}]", "controller", f"qd[{i}]"),
    ("controller", f"tau[{i}]", "plant", f"tau[{i}]"),
    *(("trajectory", f"{k}[{i}]", "controller", f"{k}[{i}]") for k in ("p_ref", "v_ref", "a_ref")))]
PAPER_COLUMNS = ("time", *(f"{inst}.{k}[{i}]" for inst, ks in (("plant", ("q", "qd", "p")),
                                                             ("trajectory", ("p_ref", "v_ref", "a_ref")),
                                                             ("controller", ("tau",))) for k in ks for i in (1, 2, 3)))


def sized(variables, size: int) -> list:
    """``variables``' inputs and outputs re-declared with ``size`` entries per vector (scalars stay), in their
    order: the variable list of a unit of the same interface for another arm."""
    out = []
    for causality in ("input", "output"):
        for base, elements in vectors(variables, causality).items():
            v = next(x for x in variables if x.name == elements[0])
            out += [v] if elements == [base] else vec(base, causality, v.unit, v.description, size=size)
    return out


def test_the_paper_arms_connections_and_columns_are_those_written_out_before():
    assert loop_connections() == PAPER_CONNECTIONS
    assert len(PAPER_CONNECTIONS) == 18
    assert COLUMNS == columns() == PAPER_COLUMNS


def test_the_paper_arms_connections_and_columns_from_its_fmus_model_descriptions(fmus):
    variables = {inst: read_description(fmus[stem]).modelVariables for inst, stem in COMPONENTS.items()}
    assert loop_connections(variables) == PAPER_CONNECTIONS
    assert columns(variables) == PAPER_COLUMNS


def _planar_connections():
    return [c for i in (1, 2) for c in (
        ("plant", f"q[{i}]", "controller", f"q[{i}]"), ("plant", f"qd[{i}]", "controller", f"qd[{i}]"),
        ("controller", f"tau[{i}]", "plant", f"tau[{i}]"),
        *(("trajectory", f"{k}[{i}]", "controller", f"{k}[{i}]") for k in ("p_ref", "v_ref", "a_ref")))]


def test_a_two_joint_two_axis_loop_from_the_planar_plants_declared_variables():
    plant = described_plant("planar2").VARIABLES
    variables = {"plant": plant, "controller": sized(TASK_SPACE_VARIABLES, 2),
                 "trajectory": sized(TRAJECTORY_VARIABLES, 2)}
    assert {v.name for v in variables["controller"] if v.causality == "input"} == {
        f"{k}[{i}]" for k in INPUTS for i in (1, 2)}
    assert loop_connections(variables) == _planar_connections()
    assert columns(variables) == ("time", "plant.q[1]", "plant.q[2]", "plant.qd[1]", "plant.qd[2]", "plant.p[1]",
                                  "plant.p[2]", "trajectory.p_ref[1]", "trajectory.p_ref[2]", "trajectory.v_ref[1]",
                                  "trajectory.v_ref[2]", "trajectory.a_ref[1]", "trajectory.a_ref[2]",
                                  "controller.tau[1]", "controller.tau[2]")


def test_a_two_joint_two_axis_loop_from_the_planar_plant_fmus_model_description(fmus):
    md = read_description(fmus["Planar2Plant"])
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["tau[1]", "tau[2]", "grip"]
    variables = {"plant": md.modelVariables, "controller": sized(TASK_SPACE_VARIABLES, 2),
                 "trajectory": sized(TRAJECTORY_VARIABLES, 2)}
    conns = loop_connections(variables)
    assert conns == _planar_connections()
    assert not any("grip" in c for c in conns)        # no unit provides it: it stays open (events set it)


def test_vectors_of_different_sizes_are_not_wired():
    variables = {"plant": described_plant("planar2").VARIABLES, "controller": TASK_SPACE_VARIABLES,
                 "trajectory": TRAJECTORY_VARIABLES}
    with pytest.raises(WiringError, match=r"plant\.q \(2 elements\) -> controller\.q \(3 elements\)"):
        loop_connections(variables)


def test_an_input_two_units_provide_is_not_wired():
    variables = {"plant": TRAJECTORY_VARIABLES, "controller": TASK_SPACE_VARIABLES,
                 "trajectory": TRAJECTORY_VARIABLES}
    with pytest.raises(WiringError, match=r"controller\.p_ref: an output of plant and trajectory"):
        loop_connections(variables)


def test_recorded_vectors_a_unit_does_not_declare_are_named():
    with pytest.raises(WiringError, match=r"plant declares no output p \(recorded: q, qd, p\)"):
        columns({"plant": [v for v in described_plant("planar2").VARIABLES if not v.name.startswith("p[")],
                 "controller": TASK_SPACE_VARIABLES, "trajectory": TRAJECTORY_VARIABLES})
    with pytest.raises(WiringError, match=r"no unit 'trajectory' to record p_ref, v_ref, a_ref"):
        columns({"plant": described_plant("planar2").VARIABLES, "controller": TASK_SPACE_VARIABLES})


def test_the_deviation_has_the_task_axes_the_result_records():
    rng = np.random.default_rng(3)
    names = ("time", "plant.p[1]", "plant.p[2]", "trajectory.p_ref[1]", "trajectory.p_ref[2]")
    r = rng.standard_normal((7, len(names))).view(np.dtype([(c, np.float64) for c in names])).reshape(7)
    d = deviation(r)
    assert d.shape == (7, 2)
    assert np.array_equal(d[:, 1], r["plant.p[2]"] - r["trajectory.p_ref[2]"])
    bad = r[["time", "plant.p[1]", "plant.p[2]", "trajectory.p_ref[1]"]]
    with pytest.raises(WiringError, match=r"the result has plant\.p\[1\], plant\.p\[2\] and trajectory\.p_ref\[1\]$"):
        deviation(bad)


def test_set_names_take_indices_of_any_number_of_digits():
    assert parse_name("plant.q0[10]") == ("plant", None, "q0", 10)
    assert parse_name("controller.nominal.I2[123]") == ("controller", "nominal.", "I2", 123)
    assert parse_name("h") == (None, None, "h", None)
    for bad in ("plant.q0[01]", "plant.q0[]", "plant.q0[-1]", "plant.q0[1"):
        with pytest.raises(InvalidParameterError, match=r"cannot parse parameter name"):
            parse_name(bad)
    # the paper arm has 3 joints: q0[10] parses and is out of its range (not a name the parser refuses)
    with pytest.raises(InvalidParameterError, match=r"index \[10\] of plant\.q0 is out of range 1\.\.3"):
        build_scenario("exp2", overrides={"plant.q0[10]": 0.0})
    with pytest.raises(InvalidParameterError, match=r"index \[0\] of controller\.K_I is out of range 1\.\.3"):
        build_scenario("exp2", overrides={"controller.K_I[0]": -1.0})
    with pytest.raises(InvalidParameterError, match=r"plant\.m2 is not a vector"):
        build_scenario("exp2", overrides={"plant.m2[1]": 3.0})
    assert build_scenario("exp2", overrides={"plant.q0[3]": 0.25}).q0[2] == 0.25


def test_the_sweeps_columns_from_the_arms_declarations_are_those_written_out_before():
    from arm_app.sweep_metrics import COLUMNS_OF, SeriesMetrics
    from arm_app.sweep_spec import TraceSpec

    assert TraceSpec().columns == ("plant.p[1]", "plant.p[2]", "plant.p[3]", "trajectory.p_ref[1]",
                                   "trajectory.p_ref[2]", "trajectory.p_ref[3]", "controller.tau[1]",
                                   "controller.tau[2]", "controller.tau[3]")
    assert COLUMNS_OF == {"max_deviation": ("max_dev_x", "max_dev_y", "max_dev_z", "max_dev_norm"),
                          "final_deviation": ("final_dev_x", "final_dev_y", "final_dev_z"),
                          "settling_time": ("settling_time", "late_dev_norm"),
                          "peak_torque": ("peak_tau_1", "peak_tau_2", "peak_tau_3"),
                          "saturation_time": ("saturation_time",)}
    m = SeriesMetrics(*(np.array([1.0, 2.0, 3.0]) * k for k in range(1, 8)))
    cols = m.columns()
    assert tuple(cols) == tuple(c for cs in COLUMNS_OF.values() for c in cs)
    assert (cols["max_dev_z"], cols["final_dev_y"], cols["peak_tau_3"]) == (3.0, 6.0, 18.0)
