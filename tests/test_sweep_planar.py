"""Sweeps of a described arm's scenario (``planar2-lift``, the planar two-link arm of ``fmu_plant/arms/planar2.toml``):
its FMU variable names checked at spec load, its columns (task axes x, z; two joints), the three backends on one
grid (the FMUs equal to the direct simulation exactly, the batch to rounding), traces, the example spec and the
command that re-runs a case."""
import shlex
from pathlib import Path

import numpy as np
import pytest

from arm_app.direct import simulate_direct
from arm_app.scenarios import build_scenario
from cosim.cli import parse_assignment
from arm_app.sweep import _fmu_blobs, open_client, read_results, run_sweep
from arm_app.sweep_metrics import metric_columns, result_metrics
from arm_app.sweep_spec import (
    RESERVED,
    TRACED,
    SpecError,
    SweepSpec,
    TraceSpec,
    check_spec,
    expand_cases,
    load_spec,
    rerun_command,
    reserved_names,
    spec_from_dict,
)
from arm_app.sweep_worker import batched_backend, batched_plan, direct_backend, fmu_stems
from cosim.__main__ import build_parser
from cosim.__main__ import main as cli
from cosim.results import read_csv

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sweep_planar.toml"
METRIC_COLUMNS = ("max_dev_x", "max_dev_z", "max_dev_norm", "final_dev_x", "final_dev_z", "settling_time",
                  "late_dev_norm", "peak_tau_1", "peak_tau_2", "saturation_time")
PLANAR_TRACED = ("plant.p[1]", "plant.p[2]", "trajectory.p_ref[1]", "trajectory.p_ref[2]", "controller.tau[1]",
                 "controller.tau[2]")
DEVIATIONS = ("max_dev_x", "max_dev_z", "max_dev_norm", "final_dev_x", "final_dev_z", "late_dev_norm",
              "settling_time", "saturation_time")


def planar(**changes) -> dict:
    """A small planar2-lift sweep (0.5 s, the lift under way from 0.2 s): payload x the nominal mass of link 1
    (the description's: 1 kg, 4 kg), 6 cases."""
    d = {"scenario": "planar2-lift", "set": {"t_end": 0.5}, "settle_band": 0.005, "settle_from": 0.3,
         "cases_per_file": 4,
         "vary": {"plant.m_load": {"grid": [0.0, 1.0, 2.5]}, "controller.nominal.mass[1]": {"grid": [4.0, 5.0]}}}
    d.update(changes)
    return d


# ------------------------------------------------------------------------------------------ spec, columns

def test_the_columns_are_the_planar_arms():
    spec = spec_from_dict(planar())
    assert spec.arm == "planar2" and spec.axes == ("x", "z")
    assert tuple(c for cs in spec.columns_of.values() for c in cs) == METRIC_COLUMNS
    assert spec.columns_of == metric_columns("planar2")
    assert {"max_dev_z", "peak_tau_2"} <= set(reserved_names("planar2"))
    assert "max_dev_y" not in reserved_names("planar2") and "peak_tau_3" not in reserved_names("planar2")
    # the traces' default: the planar arm's tip, reference and torque
    traced = spec_from_dict(planar(traces={"every": 50}))
    assert traced.traces == TraceSpec(50, PLANAR_TRACED)
    # the paper arm's stay as they were
    paper = spec_from_dict({"scenario": "exp2", "vary": {"plant.m_load": {"grid": [0.0]}}, "traces": {}})
    assert paper.arm is None and paper.axes == ("x", "y", "z") and paper.traces.columns == TRACED
    assert reserved_names() == RESERVED and "max_dev_y" in RESERVED


def test_the_fmus_a_planar_sweep_ships_are_the_arms(fmus):
    assert fmu_stems(spec_from_dict(planar())) == ("Planar2Plant", "Planar2Controller", "Planar2Trajectory")
    blobs = _fmu_blobs(spec_from_dict(planar(backend="fmu")))
    assert sorted(blobs) == ["Planar2Controller.fmu", "Planar2Plant.fmu", "Planar2Trajectory.fmu"]
    assert blobs["Planar2Plant.fmu"] == Path(fmus["Planar2Plant"]).read_bytes()
    assert fmu_stems(spec_from_dict({"scenario": "exp2", "vary": {"plant.m_load": {"grid": [0.0]}}})) == (
        "ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController")


@pytest.mark.parametrize("change, match", [
    ({"vary": {"plant.m_lod": {"grid": [1.0]}}},
     r"vary\.'plant\.m_lod': unknown parameter 'plant\.m_lod'; the planar2 arm's plant has: length\[1\]"),
    ({"vary": {"controller.nominal.mass[3]": {"grid": [1.0]}}},
     r"vary\.'controller\.nominal\.mass\[3\]': index \[3\] of controller\.nominal\.mass is out of range 1\.\.2"),
    ({"vary": {"controller.nominal.m2": {"grid": [1.0]}}},          # the paper arm's name
     r"vary\.'controller\.nominal\.m2': unknown parameter"),
    ({"vary": {"controller.dx_max": {"grid": [0.01]}}},
     r"vary\.'controller\.dx_max': controller\.dx_max is a vector: set controller\.dx_max\[1\.\.2\]"),
    ({"vary": {"trajectory.accel": {"grid": [0.5]}}},             # the configuration's name, not the FMU's
     r"vary\.'trajectory\.accel': unknown parameter 'trajectory\.accel': the FMU variable is "
     r"trajectory\.lift\.accel$"),
    ({"vary": {"trajectory.square.speed": {"grid": [0.5]}}},
     r"vary\.'trajectory\.square\.speed': trajectory\.square\.speed: scenario planar2-lift follows "
     r"trajectory\.lift\.\*"),
    ({"vary": {"controller": {"grid": ["task-space", "joint-pid"]}}},
     r"vary\.controller: controller=joint-pid: the planar2 arm has the task-space controller only"),
    ({"vary": {"max_dev_z": {"grid": [1.0]}}}, r"vary\.max_dev_z: 'max_dev_z' is a result column"),
    ({"set": {"plant.q0[3]": 0.1}}, r"set: index \[3\] of plant\.q0 is out of range 1\.\.2"),
    ({"set": {"plant.m_load": -1.0}}, r"set: plant: m_load must be >= 0, got -1\.0"),
    ({"vary": {"err": {"uniform": [-0.3, 0.3], "scale": {"controller.nominal.mass[1]": 4.0,
                                                          "controller.nominal.mas[2]": 3.0}}}},
     r"vary\.err: unknown parameter 'controller\.nominal\.mas\[2\]'"),
    ({"traces": {"columns": ["plant.p[3]"]}}, r"traces\.columns: unknown column\(s\) \['plant\.p\[3\]'\]"),
    ({"scenario": "planar3-lift"}, r"scenario must be one of \(.*'planar2-lift'\), got 'planar3-lift'"),
])
def test_a_bad_planar_spec_names_its_key(change, match):
    with pytest.raises(SpecError, match=match):
        spec_from_dict(planar(**change))


def test_a_spec_built_in_python_is_checked_against_its_arm():
    spec = spec_from_dict(planar())
    with pytest.raises(SpecError, match=r"traces\.columns: unknown column\(s\) \['plant\.p\[3\]', "):
        check_spec(SweepSpec(spec.scenario, spec.parameters, traces=TraceSpec()))     # the paper arm's columns
    bad = SweepSpec(spec.scenario, spec.parameters + (type(spec.parameters[0])("peak_tau_2", "grid", (1.0,)),))
    with pytest.raises(SpecError, match=r"vary\.peak_tau_2: 'peak_tau_2' is a result column"):
        check_spec(bad)


def test_the_cli_exits_2_on_a_bad_planar_spec(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "planar2-lift"\n[vary."controller.nominal.m3"]\ngrid = [1.0]\n')
    assert cli(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "vary.'controller.nominal.m3': unknown parameter 'controller.nominal.m3'" in capsys.readouterr().err
    bad.write_text('scenario = "planar2-lift"\n[vary."plant.m_load"]\ngrid = [1.0]\n[traces]\n'
                   'columns = ["controller.tau[3]"]\n')
    assert cli(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "traces.columns: unknown column(s) ['controller.tau[3]']" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_rerun_command_rebuilds_the_planar_case(capsys):
    spec = load_spec(EXAMPLE)
    case = expand_cases(spec)[5]
    words = shlex.split(rerun_command(spec, case))
    assert words[:6] == ["python", "-m", "cosim", "run", "planar2-lift", "--master"]
    args = build_parser().parse_args(words[3:])
    overrides = dict(parse_assignment(s) for s in args.set)
    assert overrides == dict(case.overrides)                         # values survive the text exactly
    assert build_scenario(args.scenario, args.payload, overrides) == build_scenario(
        spec.scenario, spec.payload, dict(case.overrides))
    assert cli(["sweep", str(EXAMPLE), "--show-case", "5"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[1] == rerun_command(spec, case) and "controller.nominal.mass[1]=" in out


def test_the_example_spec():
    spec = load_spec(EXAMPLE)
    assert (spec.scenario, spec.backend, spec.n_cases) == ("planar2-lift", "batched", 12)
    cases = expand_cases(spec)
    assert [len(t) for t in batched_plan(spec, cases, 2500, 2)] == [6, 6]      # one batch, on two workers


# --------------------------------------------------------------------------------------- the backends

@pytest.mark.slow
def test_batched_backend_equals_the_direct_one_for_the_planar_arm():
    """6 planar cases in one batch against each through simulate_direct: deviations and times to 1e-12, torques
    to 1e-9 relative (the paper arm's tolerances)."""
    spec = spec_from_dict(planar())
    cases = expand_cases(spec)
    a, b = batched_backend(spec, cases, None), direct_backend(spec, cases, None)
    assert [r.case for r in a] == [r.case for r in b] == list(range(6))
    assert not any(r.failed for r in a + b)
    worst = {}
    for x, y in zip(a, b):
        cx, cy = x.metrics.columns(spec.axes), y.metrics.columns(spec.axes)
        assert tuple(cx) == METRIC_COLUMNS
        for col in DEVIATIONS:
            np.testing.assert_allclose(cx[col], cy[col], rtol=0, atol=1e-12, err_msg=col)
        for col in ("peak_tau_1", "peak_tau_2"):
            np.testing.assert_allclose(cx[col], cy[col], rtol=1e-9, atol=0, err_msg=col)
        for col in METRIC_COLUMNS:
            if np.isfinite(cy[col]):
                worst[col] = max(worst.get(col, 0.0), abs(float(cx[col] - cy[col])))
    print(f"batched - direct, largest difference per column over 6 cases: {worst}")
    # the grid changes the runs: the payload the nominal model knows (1 kg, 4 kg) is tracked best
    norms = {dict(c.values)["plant.m_load"]: r.metrics.max_dev_norm for c, r in zip(cases, b)
             if dict(c.values)["controller.nominal.mass[1]"] == 4.0}
    assert norms[1.0] < 1e-4 < norms[0.0] and norms[1.0] < 1e-4 < norms[2.5]


@pytest.fixture(scope="module")
def client():
    with open_client(workers=2) as c:
        yield c


@pytest.mark.slow
def test_the_three_backends_agree_on_the_cluster(client, tmp_path, fmus):
    d = planar()
    reports = {name: run_sweep(spec_from_dict({**d, "backend": name}), tmp_path / name, client=client,
                               echo=lambda s: None) for name in ("fmu", "direct", "batched")}
    assert all(r.complete and r.n_cases == r.n_run == 6 and r.n_failed == 0 for r in reports.values())
    fmu, direct, batched = (read_results(tmp_path / k) for k in ("fmu", "direct", "batched"))
    names = ["case", "sample", "seed", "plant.m_load", "controller.nominal.mass[1]", *METRIC_COLUMNS, "failed",
             "reason"]
    assert fmu.column_names == direct.column_names == batched.column_names == names
    for col in METRIC_COLUMNS:                               # the FMUs are the direct simulation, to the bit
        np.testing.assert_array_equal(fmu.column(col).to_numpy(), direct.column(col).to_numpy(), err_msg=col)
    for col in DEVIATIONS:
        np.testing.assert_allclose(batched.column(col).to_numpy(), direct.column(col).to_numpy(), rtol=0,
                                   atol=1e-12, err_msg=col)
    for col in ("peak_tau_1", "peak_tau_2"):
        np.testing.assert_allclose(batched.column(col).to_numpy(), direct.column(col).to_numpy(), rtol=1e-9,
                                   err_msg=col)
    assert np.isfinite(direct.column("settling_time").to_numpy()).any()      # some cases settle in the band

    def largest(t):
        return max(float(np.nanmax(np.abs(t.column(c).to_numpy() - direct.column(c).to_numpy())))
                   for c in METRIC_COLUMNS)
    print(f"largest difference over {len(METRIC_COLUMNS)} metric columns x 6 cases: fmu - direct {largest(fmu)}, "
          f"batched - direct {largest(batched)}")
    # the plugin's files are gone from the workers once the sweep is over
    import os

    left = client.run(lambda dask_worker: [p for p in os.listdir(dask_worker.local_directory)
                                           if p.startswith("cosim-fmus-")])
    assert all(v == [] for v in left.values())


@pytest.mark.slow
def test_planar_traces_and_a_case_rerun_alone(client, tmp_path):
    spec = spec_from_dict(planar(backend="direct", traces={"every": 50}))
    out = tmp_path / "s"
    assert run_sweep(spec, out, client=client, echo=lambda s: None).complete
    traces = read_results(out, traces=True)
    assert traces.column_names == ["case", "time", *PLANAR_TRACED]
    assert traces.num_rows == 6 * 11                              # every 50th of 501 samples
    table = read_results(out)
    case = expand_cases(spec)[4]
    assert cli(shlex.split(rerun_command(spec, case, out=str(tmp_path / "one")))[3:]) == 0
    r = read_csv(tmp_path / "one" / "planar2-lift.csv")
    sc = build_scenario(spec.scenario, spec.payload, dict(case.overrides))
    assert sc.tau_max == (80.0, 40.0)
    m = result_metrics(r, sc.tau_max, spec.settle_band, spec.settle_from).columns(spec.axes)
    row = table.slice(4, 1).to_pylist()[0]
    np.testing.assert_equal([row[c] for c in METRIC_COLUMNS], [float(m[c]) for c in METRIC_COLUMNS])
    # the trace is the run's, sample for sample
    got = traces.filter(traces.column("case").to_numpy() == 4)
    want = simulate_direct(sc)
    for c in PLANAR_TRACED:
        np.testing.assert_array_equal(got.column(c).to_numpy(), want[c][::50], err_msg=c)


@pytest.mark.slow
def test_the_example_spec_runs(client, tmp_path):
    rep = run_sweep(EXAMPLE, tmp_path / "planar", client=client, echo=lambda s: None)
    assert rep.complete and rep.n_run == 12 and rep.n_failed == 0
    table = read_results(tmp_path / "planar")
    assert table.column_names == ["case", "sample", "seed", "plant.m_load", "mass_error", *METRIC_COLUMNS,
                                  "failed", "reason"]
    worst = {m: max(r["max_dev_norm"] for r in table.to_pylist() if r["plant.m_load"] == m) for m in (0.0, 1.0, 2.0)}
    print(f"examples/sweep_planar.toml: largest tip deviation by payload {worst} m")
    assert worst[0.0] < worst[1.0] < worst[2.0]                 # an unknown payload: larger, the heavier
