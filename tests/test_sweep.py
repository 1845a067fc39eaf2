"""Sweeps on Dask: spec, cases and seeds, the shared metrics, results on disk, crashes and resume."""
import os
import signal
import sys
import threading
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from cosim.__main__ import main as cli
from study.analysis import exp2_metrics
from arm_app.direct import simulate_direct
from cosim.results import read_csv
from arm_app.scenarios import build_scenario
from arm_app.sweep import SweepOutputError, open_client, read_results, run_sweep
from arm_app.sweep_metrics import result_metrics, series_metrics, settling_time
from arm_app.sweep_spec import (
    SpecError,
    expand_cases,
    load_spec,
    rerun_command,
    spec_from_dict,
)
from arm_app.sweep_worker import BACKENDS, Backend, batched_backend, batched_plan, direct_backend

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sweep_small.toml"

# the crashing backend below must reach the workers by value (they do not import this test module)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def client():
    with open_client(workers=2) as c:
        yield c


def small(**changes) -> dict:
    """A fast spec (exp2-integral cut to 0.5 s): two controllers x 3 payloads."""
    d = {"scenario": "exp2-integral", "set": {"t_end": 0.5}, "cases_per_file": 2,
         "vary": {"controller": {"grid": ["task-space", "joint-pid"]}, "plant.m_load": {"grid": [0, 10, 20]}}}
    d.update(changes)
    return d


# ---------------------------------------------------------------------------------------------- metrics

def test_metrics_of_a_hand_computed_case():
    t = np.arange(5) * 0.1
    dev = np.array([[0.003, 0.0, -0.004], [0.0, 0.001, 0.0], [-0.006, 0.0, 0.008],
                    [0.0012, 0.0, 0.0016], [0.0006, 0.0, -0.0008]])
    tau = np.array([[100.0, -600.0, 0.0], [0.0, 200.0, 0.0], [0.0, 0.0, 501.0], [0.0, 0.0, 0.0],
                    [700.0, 0.0, 0.0]])
    m = series_metrics(t, dev, tau, (500.0, 500.0, 500.0), settle_band=0.0015, settle_from=0.1)
    np.testing.assert_allclose(m.max_dev, [0.006, 0.001, 0.008], rtol=0, atol=1e-15)
    assert m.max_dev_norm == pytest.approx(0.01, abs=1e-15)
    np.testing.assert_allclose(m.final_dev, [0.0006, 0.0, -0.0008], rtol=0, atol=1e-15)
    # |e| after 0.1 s: 0.001, 0.010, 0.002, 0.001; the last sample outside 1.5 mm is t = 0.3
    assert m.settling_time == pytest.approx(0.3, abs=1e-12)
    assert m.late_dev_norm == pytest.approx(0.01, abs=1e-15)
    np.testing.assert_array_equal(m.peak_tau, [700.0, 600.0, 501.0])
    # held torques above the limit at t = 0 and 0.2; the last sample holds over no interval
    assert m.saturation_time == pytest.approx(0.2, abs=1e-12)
    # a batch of two cases gives each case's metrics
    b = series_metrics(t, np.stack([dev, 2 * dev]), np.stack([tau, tau / 10]), (500.0,) * 3, 0.0015, 0.1)
    assert b.max_dev_norm.tolist() == pytest.approx([0.01, 0.02], abs=1e-15)
    assert b.saturation_time.tolist() == pytest.approx([0.2, 0.0], abs=1e-12)
    assert b.settling_time[0] == pytest.approx(0.3, abs=1e-12) and np.isnan(b.settling_time[1])


def test_settling_time_at_the_edges():
    t = np.array([0.0, 1.0, 2.0])
    assert settling_time(t, [0.0, 0.1, 0.0], band=0.5) == 0.0          # never outside: from the start
    assert np.isnan(settling_time(t, [0.0, 0.0, 1.0], band=0.5))        # outside at the end: never
    assert settling_time(t, [-1.0, 0.2, 0.0], band=0.5) == 1.0          # by magnitude


def test_metrics_of_a_run_agree_with_the_experiment_figures():
    sc = build_scenario("exp2", "mass")
    r = simulate_direct(sc)
    m = result_metrics(r, sc.plant.tau_max, 2e-3, 3.0)
    ref = exp2_metrics(sc, r)
    assert m.final_dev[2] * 1e3 == ref["z_dev_end_mm"]
    assert m.peak_tau.tolist() == ref["tau_peak"]
    assert m.max_dev[2] * 1e3 == pytest.approx(ref["z_dev_peak_mm"], abs=1e-12)
    assert np.isnan(m.settling_time)                                   # exp2 never settles (277 mm at 4 s)
    assert m.saturation_time > 0                                       # tau2 commanded to 538 N m > 500


def test_batched_backend_equals_the_direct_one_case_by_case():
    """Task-space cases run in batches (one per step size), the joint PID and the estimating controller
    alone through simulate_direct; every row equals the direct backend's: deviations to 1e-12 m, torques
    to 1e-9 relative, settling and saturation times to 1e-12 s (the same samples), failures word for word."""
    spec = spec_from_dict(small(samples=3, seed=5, settle_from=0.5, set={"t_end": 1.0, "plant.tau_max[2]": 450.0},
                                vary={"controller": {"grid": ["task-space", "joint-pid", "task-space-estimation"]},
                                      "h": {"grid": [1e-3, 5e-4]}, "plant.q0[3]": {"grid": [1.2, 0.0]},
                                      "plant.m_load": {"uniform": [0.0, 30.0]}}))
    cases = expand_cases(spec)
    tasks = batched_plan(spec, cases, 1000, 2)
    assert sorted(c.index for t in tasks for c in t) == list(range(36))
    batched_tasks = [t for t in tasks if len(t) > 1]
    assert [len(t) for t in batched_tasks] == [3, 3, 3, 3]             # 6 task-space cases per h, two workers
    assert all({dict(c.values)["controller"] for c in t} == {"task-space"} for t in batched_tasks)
    assert all(len({dict(c.values)["h"] for c in t}) == 1 for t in batched_tasks)
    a, b = batched_backend(spec, cases, None), direct_backend(spec, cases, None)
    assert [r.case for r in a] == [c.index for c in cases]
    straight = [r for r, c in zip(a, cases) if dict(c.values)["plant.q0[3]"] == 0.0]
    bent = [r for r, c in zip(a, cases) if dict(c.values)["plant.q0[3]"] == 1.2]
    assert all(r.failed and "elbow straight" in r.reason for r in straight)       # at t = 0
    assert any(r.failed and "from the waist axis" in r.reason for r in bent)      # mid-run, heavy payloads
    assert sum(not r.failed for r in bent) >= 10
    for x, y in zip(a, b):
        assert (x.case, x.failed, x.reason) == (y.case, y.failed, y.reason)
        if x.failed:
            assert x.reason.startswith("SingularPoseError: singular pose") and x.metrics is None
            continue
        cx, cy = x.metrics.columns(), y.metrics.columns()
        for col in ("max_dev_x", "max_dev_y", "max_dev_z", "max_dev_norm", "final_dev_x", "final_dev_y",
                    "final_dev_z", "late_dev_norm", "settling_time", "saturation_time"):
            np.testing.assert_allclose(cx[col], cy[col], rtol=0, atol=1e-12, err_msg=col)
        for col in ("peak_tau_1", "peak_tau_2", "peak_tau_3"):
            np.testing.assert_allclose(cx[col], cy[col], rtol=1e-9, atol=0, err_msg=col)
    assert max(r.metrics.saturation_time for r in a if not r.failed) > 0       # some cases saturate
    # with traces every case runs alone (the batch records no states)
    traced = spec_from_dict(small(traces={"every": 10, "columns": ["plant.q[2]"]}))
    assert [len(t) for t in batched_plan(traced, expand_cases(traced), 1000, 2)] == [1] * 6


def test_batched_plan_cuts_a_group_into_a_multiple_of_the_workers():
    spec = spec_from_dict(small(samples=10, vary={"plant.m_load": {"uniform": [0, 30]}}))
    cases = expand_cases(spec)
    assert [len(t) for t in batched_plan(spec, cases, 4, 2)] == [3, 3, 2, 2]
    assert [len(t) for t in batched_plan(spec, cases, 1000, 2)] == [5, 5]
    assert [len(t) for t in batched_plan(spec, cases, 1000, 1)] == [10]
    assert [len(t) for t in batched_plan(spec, cases[:1], 1000, 2)] == [1]
    assert [c.index for t in batched_plan(spec, cases, 4, 2) for c in t] == list(range(10))


# ------------------------------------------------------------------------------------------ spec, cases

@pytest.mark.parametrize("change, match", [
    ({"scenario": "exp9"}, "scenario must be one of"),
    ({"vary": {"plant.m_lod": {"grid": [1]}}}, r"vary\.'plant\.m_lod': unknown parameter 'plant\.m_lod'"),
    ({"vary": {"plant.m_load": {"uniform": [0]}}}, r"vary\.'plant\.m_load'\.uniform must be \[low, high\]"),
    ({"vary": {"plant.m_load": {"uniform": [1, 2], "grid": [1]}}}, r"needs exactly one of"),
    ({"vary": {"plant.m_load": {"log-uniform": [0, 2]}}}, r"log-uniform: low must be > 0"),
    ({"vary": {"controller": {"grid": ["task-space", "pid"]}}}, r"vary\.controller: controller must be one of"),
    ({"vary": {"failed": {"grid": [1]}}}, r"'failed' is a result column"),
    ({"samples": 3}, r"samples = 3, but no parameter is sampled"),
    ({"set": {"controller.K_I[4]": -1}}, r"set: index \[4\] of controller\.K_I is out of range"),
    ({"settle_from": 9.0}, r"settle_from = 9\.0 is after the end of the run"),
    ({"backend": "gpu"}, r"backend must be one of"),
    ({"metrics": ["max_deviation", "rms"]}, r"metrics must be a non-empty list"),
    ({"traces": {"every": 10, "columns": ["plant.x[1]"]}}, r"traces\.columns: unknown column\(s\) \['plant\.x\[1\]'\]"),
    ({"colour": "red"}, r"unknown key\(s\) \['colour'\]"),
])
def test_spec_errors_name_the_key(change, match):
    with pytest.raises(SpecError, match=match):
        spec_from_dict(small(**change))


def test_cli_spec_errors_exit_2_naming_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "exp2"\n[vary."plant.m_lod"]\ngrid = [1.0]\n')
    assert cli(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "vary.'plant.m_lod'" in capsys.readouterr().err
    bad.write_text("scenario = \n")
    assert cli(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "is not valid TOML" in capsys.readouterr().err
    assert cli(["sweep", str(EXAMPLE), "--show-case", "12"]) == 2
    assert "cases 0..11" in capsys.readouterr().err
    assert cli(["sweep", str(EXAMPLE), "--out", str(tmp_path / "o"), "--scheduler", "nohost"]) == 2
    assert "--scheduler nohost: cannot connect to a Dask scheduler: missing port" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cases_grid_times_samples_with_recorded_seeds():
    spec = spec_from_dict(small(samples=4, seed=7, vary={
        "controller": {"grid": ["task-space", "joint-pid"]}, "plant.m_load": {"uniform": [0, 30]},
        "err": {"normal": [0.0, 0.1], "scale": {"controller.nominal.m2": 25.0, "controller.nominal.m3": 20.0}}}))
    cases = expand_cases(spec)
    assert [c.index for c in cases] == list(range(8)) == list(range(spec.n_cases))
    again = expand_cases(spec_from_dict(small(samples=4, seed=7, vary={
        "controller": {"grid": ["task-space", "joint-pid"]}, "plant.m_load": {"uniform": [0, 30]},
        "err": {"normal": [0.0, 0.1], "scale": {"controller.nominal.m2": 25.0, "controller.nominal.m3": 20.0}}})))
    assert cases == again                                                 # reproducible from the seed
    first, second = cases[:4], cases[4:]
    assert [c.values[1:] for c in first] == [c.values[1:] for c in second]   # same draws at each grid point
    assert len({c.seed for c in first}) == 4
    for c in cases:
        v, o = dict(c.values), dict(c.overrides)
        assert 0 <= v["plant.m_load"] <= 30 and o["plant.m_load"] == v["plant.m_load"]
        assert o["controller.nominal.m2"] == 25.0 * (1.0 + v["err"])
        assert o["controller.nominal.m3"] == 20.0 * (1 + v["err"])
        assert o["t_end"] == 0.5 and "err" not in o


def test_rerun_command_rebuilds_the_case():
    import shlex

    from cosim.__main__ import build_parser
    from cosim.cli import parse_assignment

    spec = load_spec(EXAMPLE)
    case = expand_cases(spec)[7]
    words = shlex.split(rerun_command(spec, case))
    assert words[:8] == ["python", "-m", "cosim", "run", "exp2-integral", "--master", "direct", "--payload"]
    args = build_parser().parse_args(words[3:])
    overrides = dict(parse_assignment(s) for s in args.set)
    assert overrides == dict(case.overrides)                             # values survive the text exactly
    assert build_scenario(args.scenario, args.payload, overrides) == build_scenario(
        spec.scenario, spec.payload, dict(case.overrides))


# ----------------------------------------------------------------------------------------- on the cluster

def test_example_spec_runs_and_a_case_reruns_alone(client, tmp_path):
    out = tmp_path / "small"
    rep = run_sweep(EXAMPLE, out, client=client, echo=lambda s: None)
    assert rep.complete and rep.n_cases == rep.n_run == 12 and rep.n_failed == 0
    table = read_results(out)
    assert table.column("case").to_pylist() == list(range(12))
    assert len(list(out.glob("cases-*.parquet"))) == 3                   # 4 cases per file
    traces = read_results(out, traces=True)
    assert traces.num_rows == 12 * 41                                    # every 100th of 4001 samples
    # case 7 alone, through the command line it prints
    spec = load_spec(EXAMPLE)
    case = expand_cases(spec)[7]
    args = rerun_command(spec, case, out=str(tmp_path / "one")).split()[3:]
    assert cli(args) == 0
    r = read_csv(tmp_path / "one" / "exp2-integral.csv")
    m = result_metrics(r, (500.0,) * 3, spec.settle_band, spec.settle_from)
    row = table.slice(7, 1).to_pylist()[0]
    np.testing.assert_equal([row["max_dev_norm"], row["settling_time"], row["peak_tau_2"], row["final_dev_z"]],
                            [m.max_dev_norm, m.settling_time, m.peak_tau[1], m.final_dev[2]])
    # nothing replaces a finished sweep
    with pytest.raises(SweepOutputError, match="already holds a sweep .complete.; pass --resume"):
        run_sweep(EXAMPLE, out, client=client, echo=lambda s: None)


def test_a_raising_case_is_recorded_as_failed_with_its_reason(client, tmp_path):
    spec = spec_from_dict(small(vary={"plant.q0[3]": {"grid": [0.0, 1.2]}, "plant.m_load": {"grid": [0, 10]}}))
    rep = run_sweep(spec, tmp_path / "s", client=client, echo=lambda s: None)
    assert rep.complete and rep.n_failed == 2
    rows = read_results(tmp_path / "s").to_pylist()
    assert [r["failed"] for r in rows] == [True, True, False, False]
    assert all(r["reason"].startswith("SingularPoseError: singular pose") for r in rows[:2])
    assert all(np.isnan(r["max_dev_norm"]) for r in rows[:2]) and all(r["reason"] == "" for r in rows[2:])
    assert all(np.isfinite(r["max_dev_norm"]) for r in rows[2:])


def test_resume_runs_only_the_missing_cases(client, tmp_path):
    spec = spec_from_dict(small())
    out = tmp_path / "s"
    run_sweep(spec, out, client=client, echo=lambda s: None)
    before = read_results(out)
    sorted(out.glob("cases-*.parquet"))[1].unlink()                     # 2 of 6 cases lost, as if interrupted
    rep = run_sweep(spec, out, client=client, resume=True, echo=lambda s: None)
    assert (rep.n_skipped, rep.n_run, rep.complete) == (4, 2, True)
    after = read_results(out)
    assert after.column("case").to_pylist() == list(range(6))
    np.testing.assert_equal(after.to_pydict(), before.to_pydict())                # the same results
    other = spec_from_dict(small(seed=3, samples=2, vary={"plant.m_load": {"uniform": [0, 1]}}))
    with pytest.raises(SweepOutputError, match="holds a sweep of another spec"):
        run_sweep(other, out, client=client, resume=True, echo=lambda s: None)


def _worker_pids(client) -> list[int]:
    return sorted(client.run(os.getpid).values())


def _wait_workers(client, n=2, timeout=600.0):
    # the nannies restart killed workers; on a loaded machine that takes longer than Dask's usual seconds (a
    # wait, not a limit on speed)
    client.wait_for_workers(n, timeout=timeout)


def test_killing_a_worker_mid_sweep_loses_no_case(client, tmp_path):
    spec = spec_from_dict(small(set={"t_end": 1.0}, vary={"controller": {"grid": ["task-space", "joint-pid"]},
                                                           "plant.m_load": {"grid": list(range(12))}}))
    out = tmp_path / "s"
    pids = _worker_pids(client)
    killed = []

    def kill_when_started():
        deadline = time.monotonic() + 60
        while not list(out.glob("cases-*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])

    killer = threading.Thread(target=kill_when_started)
    killer.start()
    try:
        rep = run_sweep(spec, out, client=client, echo=lambda s: None)
    finally:
        killer.join()
    assert killed and killed[0] not in _worker_pids(client)              # that worker died and was replaced
    cases = read_results(out).column("case").to_pylist()
    assert sorted(cases) == list(range(24)) and len(cases) == len(set(cases))   # each case exactly once
    assert rep.complete and rep.n_failed == 0
    _wait_workers(client)


def _segfault_on_case_1(spec, cases, bundle):
    """A backend whose case 1 kills its worker process (SIGSEGV), as a crashing FMU would."""
    if any(c.index == 1 for c in cases):
        os.kill(os.getpid(), signal.SIGSEGV)
    return direct_backend(spec, cases, bundle)


def test_a_case_that_kills_its_worker_twice_is_recorded_failed(client, tmp_path):
    spec = spec_from_dict(small())
    rep = run_sweep(spec, tmp_path / "s", client=client, backend=Backend("crashing", _segfault_on_case_1),
                    echo=lambda s: None)
    rows = read_results(tmp_path / "s").to_pylist()
    assert [r["case"] for r in rows] == list(range(6)) and rep.complete
    assert [r["failed"] for r in rows] == [False, True, False, False, False, False]
    assert rows[1]["reason"].startswith("KilledWorker")
    _wait_workers(client)


def _dies_twice_with_case_4(counter: str, spec, cases, bundle):
    """A backend whose case 4 is lost with its worker the first two times it runs (as a case is when another case
    beside it kills their worker), then runs."""
    if any(c.index == 4 for c in cases):
        path = Path(counter)
        n = int(path.read_text()) if path.exists() else 0
        path.write_text(str(n + 1))
        if n < 2:
            os.kill(os.getpid(), signal.SIGSEGV)
    return direct_backend(spec, cases, bundle)


def test_a_case_lost_with_its_worker_is_run_again_alone_before_it_is_recorded_failed(client, tmp_path):
    import functools

    spec = spec_from_dict(small())
    counter = tmp_path / "case4-runs"
    rep = run_sweep(spec, tmp_path / "s", client=client, echo=lambda s: None,
                    backend=Backend("flaky", functools.partial(_dies_twice_with_case_4, str(counter))))
    rows = read_results(tmp_path / "s").to_pylist()
    assert [r["case"] for r in rows] == list(range(6)) and rep.complete and rep.n_failed == 0, \
        [(r["case"], r["reason"]) for r in rows if r["failed"]]
    assert int(counter.read_text()) == 3             # lost twice (Dask's KilledWorker), then alone: it ran
    _wait_workers(client)


def test_fmu_and_batched_backends_equal_direct(client, tmp_path, fmus):
    d = small(set={"t_end": 0.2}, vary={"controller": {"grid": ["task-space", "joint-pid", "task-space-estimation"]},
                                         "plant.m_load": {"grid": [0, 10, 20]}})
    fmu = run_sweep(spec_from_dict({**d, "backend": "fmu"}), tmp_path / "fmu", client=client, echo=lambda s: None)
    direct = run_sweep(spec_from_dict({**d, "backend": "direct"}), tmp_path / "direct", client=client,
                       echo=lambda s: None)
    batched = run_sweep(spec_from_dict(d), tmp_path / "batched", client=client, echo=lambda s: None)   # default
    assert fmu.complete and direct.complete and batched.complete and fmu.n_failed == batched.n_failed == 0
    a, b, c = (read_results(tmp_path / k) for k in ("fmu", "direct", "batched"))
    for col in ("max_dev_norm", "final_dev_x", "final_dev_z", "peak_tau_2", "late_dev_norm"):
        np.testing.assert_allclose(a.column(col).to_numpy(), b.column(col).to_numpy(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(c.column(col).to_numpy(), b.column(col).to_numpy(), rtol=0, atol=1e-9)
    # the plugin's files are gone from the workers once the sweep is over
    left = client.run(lambda dask_worker: [p for p in os.listdir(dask_worker.local_directory)
                                           if p.startswith("cosim-fmus-")])
    assert all(v == [] for v in left.values())
    assert set(BACKENDS) == {"batched", "direct", "fmu"} and spec_from_dict(d).backend == "batched"
