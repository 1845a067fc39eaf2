"""The FMUs in a non-Python host: the ``ecos`` command-line master from the ecospy wheel.

Locally these tests skip with the reason when the host cannot run (no ecospy, no
libtbb12, no shared libpython); under CI=true they fail instead.
"""
import numpy as np
import pytest

from conftest import in_ci
from cosim.direct import simulate_direct
from cosim.mapping import fmu_parameters
from cosim.native import NativeHostUnavailable, ecos_executable, environment_script, read_ecos_csv, run_ecos
from cosim.scenarios import build_scenario
from cosim.ssp import COMPONENTS, write_ssp


@pytest.fixture(scope="module")
def ecos():
    try:
        return ecos_executable()
    except NativeHostUnavailable as exc:
        if in_ci():
            pytest.fail(f"native host unavailable in CI: {exc}")
        pytest.skip(str(exc))


def test_environment_script_names_libpython_and_numpy():
    script = environment_script()
    assert "export LD_PRELOAD=" in script and "libpython3" in script
    assert "export PYTHONPATH=" in script


def test_ecos_runs_the_plant_fmu_alone(ecos, fmus, tmp_path):
    res = run_ecos(fmus["ArmPlant"], stop_time=0.5, step_size=1e-3, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = read_ecos_csv(tmp_path / "ArmPlant.csv")
    sc = build_scenario("exp2", "mass")        # the FMU's default q0 is the exp2 start pose
    # ecos accumulates t += h and may stop one step short of stopTime
    assert out["time"][-1] == pytest.approx(0.5, abs=1.01e-3)
    assert out["instance.q[2]"][0] == pytest.approx(sc.q0[1], abs=1e-6)
    # with no torque the arm falls under gravity: q2 decreases
    assert out["instance.q[2]"][-1] < out["instance.q[2]"][0] - 0.1


@pytest.mark.parametrize("name, payload", [("exp2-integral", "weight"), ("exp1", "mass")])
def test_ecos_runs_the_closed_loop_from_an_ssp_file(ecos, fmus, tmp_path, name, payload):
    sc = build_scenario(name, payload)
    ssp = write_ssp(tmp_path / f"{name}.ssp", name, {i: fmus[n] for i, n in COMPONENTS.items()},
                    fmu_parameters(sc), 0.0, sc.t_end)
    res = run_ecos(ssp, stop_time=sc.t_end, step_size=sc.h, cwd=tmp_path, parameter_set="scenario")
    assert res.returncode == 0, res.stderr
    out = read_ecos_csv(tmp_path / f"{name}.csv")
    assert out["plant.m_load"][0] == sc.plant.m_load       # the SSP's parameter set was applied
    ref = simulate_direct(sc)
    n = len(out["time"])
    assert n >= len(ref) - 1                        # see above: maybe one step short
    np.testing.assert_allclose(out["time"], ref["time"][:n], atol=1e-9)
    ref = ref[:n]
    # ecos is a Jacobi master (the torque reaches the plant one step later) and its CSV
    # has 6 digits; against our zero-delay direct simulation a 1 mm band is the check
    for i in (1, 2, 3):
        dev = np.abs(out[f"plant.p[{i}]"] - ref[f"plant.p[{i}]"])
        assert dev.max() < 1e-3, (i, dev.max())
