"""OMSimulator (OpenModelica's SSP master, built outside the repository: /work/hosts/README.md) runs every
scenario's SSP file as exported, with the pythonfmu FMUs and with the C FMUs, with no environment, and equals our
Gauss-Seidel run (its algorithm) at h = 2^-10 s; exp2-pick-place's gripper events too (the file's signal source
unit), to past the place event. Skipped where OMSimulator is not built (``$OMSIMULATOR``, else
/work/hosts/bin/OMSimulator)."""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from arm_app.scenarios import PAPER_SCENARIOS, build_scenario
from arm_app.systems import export_ssp, scenario_system, simulate_fmus, simulate_ssp

H = 2.0 ** -10
T_END = 1.0
NAMES = list(PAPER_SCENARIOS)   # the described arms' scenarios: test_omsimulator_runs_the_planar_arms_file_as_our_run


def _omsimulator() -> Path:
    path = Path(os.environ.get("OMSIMULATOR", "/work/hosts/bin/OMSimulator"))
    if not path.is_file():
        pytest.skip(f"OMSimulator not built here ({path}; set OMSIMULATOR): /work/hosts/README.md")
    return path


def read_mat(path: Path) -> dict:
    """The signals of an OMSimulator result file (MATLAB v4, the Dymola result layout), by name; the last row at
    each time (OMSimulator writes a communication point before and after the connections are updated)."""
    import scipy.io as sio

    m = sio.loadmat(str(path), chars_as_strings=False)
    names = ["".join(m["name"][:, j]).rstrip("\x00 ").strip() for j in range(m["name"].shape[1])]
    info, data = m["dataInfo"], m["data_2"]
    out = {}
    for j, n in enumerate(names):
        which, col = int(info[0, j]), int(info[1, j])
        if which in (0, 2):
            out[n] = data[abs(col) - 1, :] * (1 if col > 0 else -1)
    t = out["time"]
    last = np.r_[t[1:] != t[:-1], True]
    return {k: v[last] for k, v in out.items()}


@pytest.mark.slow
@pytest.mark.parametrize("units", ["pythonfmu", "c"])
@pytest.mark.parametrize("name", NAMES)
def test_omsimulator_runs_the_exported_file_as_our_gauss_seidel_run(fmus, tmp_path, name, units):
    oms = _omsimulator()
    events = build_scenario(name).events
    t_end = max(T_END, *(t + 0.25 for t, *_ in events)) if events else T_END      # past the last event
    sc = build_scenario(name, overrides={"h": H, "t_end": t_end})
    swap = None
    if units == "c":                     # every unit's C FMU (the joint controller's where the scenario has it)
        from arm_app import build_c

        c = build_c.ensure_built()
        swap = {u.name: c[u.fmu.stem] for u in scenario_system(sc, fmus).units}
        if getattr(sc.controller, "estimator_kind", None) == "iv" and sc.controller.payload_estimation:
            del swap["controller"]       # the C TaskSpaceController has no IV estimator (it refuses it)
    path = export_ssp(sc, tmp_path / f"{name}.ssp", fmus, swap=swap)
    ours = simulate_ssp(path, sc, "gauss-seidel")
    if events:                           # the file's run is the run with the events (tests/test_sources.py)
        direct = simulate_fmus(sc, "gauss-seidel", scenario_system(sc, fmus, swap))
        assert all(np.array_equal(ours[c], direct[c]) for c in ours.dtype.names)
    res = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(oms), str(path), f"--stopTime={t_end!r}",
                          f"--resultFile={name}.mat"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log[-3000:]
    assert "error" not in log.lower() and "warning" not in log.lower(), log[-3000:]
    theirs = read_mat(tmp_path / f"{name}.mat")
    prefix = next(k for k in theirs if k.endswith(".plant.q[1]"))[: -len("plant.q[1]")]
    assert np.array_equal(theirs["time"], ours["time"])
    worst = {}
    for column in ours.dtype.names:
        if column != "time" and prefix + column in theirs:
            worst[column] = float(np.max(np.abs(theirs[prefix + column] - ours[column])))
    assert {c for c in worst if c.startswith("plant.p")} == {"plant.p[1]", "plant.p[2]", "plant.p[3]"}
    assert max(worst[c] for c in worst if c.startswith(("plant.p", "plant.q"))) <= 1e-9, worst


@pytest.mark.slow
@pytest.mark.parametrize("units", ["pythonfmu", "c"])
def test_omsimulator_runs_the_planar_arms_file_as_our_run(fmus, tmp_path, units):
    """planar2-lift's file (its pythonfmu or its C FMUs): OMSimulator's run equals ours to 0.0 on every recorded
    column."""
    oms = _omsimulator()
    sc = build_scenario("planar2-lift", overrides={"h": H, "t_end": T_END})
    swap = None
    if units == "c":
        from arm_app import build_c

        c = build_c.ensure_built()
        swap = {u.name: c[u.fmu.stem] for u in scenario_system(sc, fmus).units}
    path = export_ssp(sc, tmp_path / "planar2.ssp", fmus, swap=swap)
    ours = simulate_ssp(path, sc, "gauss-seidel")
    res = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(oms), str(path), f"--stopTime={T_END!r}",
                          "--resultFile=planar2.mat"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log[-3000:]
    assert "error" not in log.lower() and "warning" not in log.lower(), log[-3000:]
    theirs = read_mat(tmp_path / "planar2.mat")
    prefix = next(k for k in theirs if k.endswith(".plant.q[1]"))[: -len("plant.q[1]")]
    assert np.array_equal(theirs["time"], ours["time"])
    worst = {c: float(np.max(np.abs(theirs[prefix + c] - ours[c]))) for c in ours.dtype.names
             if c != "time" and prefix + c in theirs}
    assert set(worst) == set(ours.dtype.names) - {"time"} and len(worst) == 14
    assert max(worst.values()) == 0.0, worst
