"""The FMUs in a non-Python host: the ``ecos`` command-line master from the ecospy wheel, and the loader shim.

Every ecos run here has ``PYTHONPATH`` and ``LD_PRELOAD`` unset: the FMUs built
here carry the loader shim (libpython made global, the interpreter finalized
before pythonfmu's static destructor) and add the build's package directories
themselves (``fmu_common.host_env``). Locally these tests skip with the reason
when the host cannot run (no ecospy, no libtbb12, no shared libpython, no C
compiler); under CI=true they fail instead.
"""
import ctypes
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, in_ci
from arm_app.build import SITE_DIRS, fmu_site_dirs, native_tools, site_dirs
from arm_app.direct import simulate_direct
from arm_app.mapping import fmu_parameters
from cosim.native import (
    HAND_MADE,
    NativeHostUnavailable,
    ecos_executable,
    environment_script,
    host_environment,
    libpython,
    read_ecos_csv,
    run_ecos,
)
from arm_app.scenarios import build_scenario
from arm_app.wiring import COMPONENTS, loop_connections
from cosim.ssp import write_ssp
from arm_app.systems import export_ssp, simulate_fmus

pytestmark = pytest.mark.native

CSV_HALF_UNIT = 5e-7 + 1e-12      # ecos prints 6 decimals: a printed value is within half a unit of the true one


def unavailable(reason: str):
    if in_ci():
        pytest.fail(f"native host unavailable in CI: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def ecos():
    try:
        return ecos_executable()
    except NativeHostUnavailable as exc:
        unavailable(str(exc))


@pytest.fixture(scope="module")
def shim():
    tools = native_tools()
    if not tools.shim:
        unavailable(f"the FMUs carry no loader shim: {tools.missing}")
    return tools


@pytest.fixture(scope="module")
def readelf():
    exe = shutil.which("readelf")
    if exe is None:
        unavailable("readelf (binutils) is not installed")
    return exe


def dynamic_section(readelf, library: Path) -> list[tuple[str, str]]:
    """``(tag, value)`` rows of ``readelf -d``, e.g. ``("NEEDED", "libc.so.6")``."""
    out = subprocess.run([readelf, "-d", str(library)], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        parts = line.split(None, 2)
        if len(parts) == 3 and parts[1].startswith("(") and parts[1].endswith(")"):
            value = parts[2].split("[", 1)[-1].rstrip("]") if "[" in parts[2] else parts[2]
            rows.append((parts[1][1:-1], value))
    return rows


def extract(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def test_environment_script_lists_libpython_and_every_fmus_packages(fmus):
    script = environment_script(fmu_site_dirs())
    assert f"export LD_PRELOAD={libpython()}" in script
    path = next(line for line in script.splitlines() if line.startswith("export PYTHONPATH="))
    entries = path.split("=", 1)[1].split(os.pathsep)
    import numpy

    assert str(Path(numpy.__file__).resolve().parents[1]) in entries
    for name in fmus:
        assert f"# {name}: " in script
        assert set(site_dirs(name)) <= set(entries), name
    if "PinocchioArmPlant" in fmus:
        import pinocchio

        # behind pin's .pth file: PYTHONPATH must name it itself
        assert str(Path(pinocchio.__file__).resolve().parents[1]) in entries


def test_host_environment_drops_hand_made_variables():
    env = host_environment({"PYTHONPATH": "/x", "LD_PRELOAD": "/y.so", "HOME": "/h"})
    assert env == {"HOME": "/h"}
    assert HAND_MADE == ("PYTHONPATH", "LD_PRELOAD")


def test_every_fmu_records_its_package_directories(fmus):
    for name, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            listed = z.read(SITE_DIRS).decode().splitlines()
        assert listed == site_dirs(name), name


def test_host_env_adds_site_dirs_with_their_pth_files_after_resources_before_site_packages(tmp_path):
    # a site dir whose .pth file names a second directory (as pin's cmeel.pth does for Pinocchio)
    site_dir, hidden = tmp_path / "site", tmp_path / "hidden"
    site_dir.mkdir()
    hidden.mkdir()
    (hidden / "behind_pth.py").write_text("VALUE = 42\n")
    (site_dir / "extra.pth").write_text(f"{hidden}\n")
    (tmp_path / "link").symlink_to(site_dir)      # the same directory under another name
    code = (
        "import site, sys\n"
        "sys.path.insert(0, 'RESOURCES')\n"
        "from fmu_common.host_env import add_site_dirs\n"
        f"added = add_site_dirs([{str(site_dir)!r}, {str(tmp_path / 'missing')!r}])\n"
        "import behind_pth\n"
        "own = min(sys.path.index(p) for p in site.getsitepackages() if p in sys.path)\n"
        "print(added, behind_pth.VALUE, sys.path.index('RESOURCES') < sys.path.index(added[0]) < own,"
        f" add_site_dirs(added + [{str(tmp_path / 'link')!r}]))\n"
    )
    env = {**host_environment(), "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"{[str(site_dir), str(hidden)]} 42 True []"


def test_fmu_library_is_the_c_front_of_pythonfmu(fmus, shim, readelf, tmp_path):
    for name, fmu in fmus.items():
        lib = extract(fmu, tmp_path / name) / "binaries" / "linux64"
        rows = dynamic_section(readelf, lib / f"{name}.so")
        needed = [v for t, v in rows if t == "NEEDED"]
        assert needed[0] == libpython().name, (name, needed)            # pythonfmu's is loaded by the front
        assert f"{name}_pythonfmu.so" not in needed and (lib / f"{name}_pythonfmu.so").is_file(), name
        assert dict(rows)["RUNPATH"] == str(libpython().parent), name
        assert "NODELETE" in dict(rows)["FLAGS_1"], name
        out = subprocess.run(["nm", "-D", "--defined-only", str(lib / f"{name}.so")], capture_output=True,
                             text=True, check=True).stdout
        exported = {line.split()[-1] for line in out.splitlines() if line.split()[1:2] == ["T"]}
        assert exported and all(e.startswith("fmi2") for e in exported), (name, exported)
        handle = ctypes.CDLL(str(lib / f"{name}.so"))
        handle.fmi2GetVersion.restype = ctypes.c_char_p
        assert handle.fmi2GetVersion() == b"2.0"
        assert not hasattr(handle, "finalizePythonInterpreter")     # the front's own symbols only


@pytest.mark.parametrize("compiler", ["missing", "broken"])
def test_build_without_a_working_compiler_still_builds_and_says_what_a_host_needs(tmp_path, readelf, compiler):
    cc = tmp_path / "cc"
    if compiler == "broken":
        cc.write_text("#!/bin/sh\necho 'cc: cannot compile' >&2\nexit 1\n")
        cc.chmod(0o755)
    env = {**os.environ, "CC": str(cc), "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(tmp_path), "--check",
                          "TaskTrajectory"], env=env, capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    if compiler == "missing":
        assert f"FMUs built without the native shim: no C compiler ({cc} not found)." in res.stdout
    else:
        assert "RuntimeWarning: TaskTrajectory.fmu: the loader shim did not build" in res.stderr
        assert "cc: cannot compile" in res.stderr
        assert "FMUs built without the native shim: the loader shim did not build" in res.stdout
    assert "without the loader shim: TaskTrajectory\n" in res.stdout
    assert f"export LD_PRELOAD={libpython()}\n" in res.stdout
    assert "fmpy.validation.validate_fmu: no problems" in res.stdout
    lib = extract(tmp_path / "TaskTrajectory.fmu", tmp_path / "x") / "binaries" / "linux64"
    assert sorted(p.name for p in lib.iterdir()) == ["TaskTrajectory.so"]      # pythonfmu's library, unwrapped
    rows = dynamic_section(readelf, lib / "TaskTrajectory.so")
    assert ("SONAME", "libpythonfmu-export.so") in rows
    assert [v for t, v in rows if t == "NEEDED" and v.startswith("libpython")] == []
    assert (tmp_path / "x" / SITE_DIRS).read_text().splitlines() == site_dirs("TaskTrajectory")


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


def test_ecos_steps_the_pinocchio_plant_like_the_arm_plant(ecos, fmus, tmp_path):
    if "PinocchioArmPlant" not in fmus:
        unavailable("pin (Pinocchio) is not installed: no PinocchioArmPlant.fmu")
    outs = {}
    for name in ("ArmPlant", "PinocchioArmPlant"):
        cwd = tmp_path / name
        cwd.mkdir()
        res = run_ecos(fmus[name], stop_time=0.5, step_size=1e-3, cwd=cwd)
        assert res.returncode == 0, res.stderr
        outs[name] = read_ecos_csv(cwd / f"{name}.csv")
    ours, pin = outs["ArmPlant"], outs["PinocchioArmPlant"]
    assert len(pin["time"]) == len(ours["time"]) >= 499
    assert pin["instance.q[2]"][-1] < pin["instance.q[2]"][0] - 0.1       # it really stepped: the arm fell
    for v in ("q[2]", "q[3]", "p[1]", "p[3]"):
        # the two dynamics agree to 1e-12 (tests/test_pinocchio_plant.py); here each side is printed to 6 decimals
        np.testing.assert_allclose(pin[f"instance.{v}"], ours[f"instance.{v}"], rtol=0, atol=2 * CSV_HALF_UNIT)


def test_ecos_cli_runs_the_closed_loop_repeatedly_and_equals_our_jacobi_run(ecos, fmus, tmp_path):
    sc = build_scenario("exp2", "mass")
    ssp = export_ssp(sc, tmp_path / "exp2.ssp", fmus)
    ours = simulate_fmus(sc, "jacobi")
    for run in range(3):
        cwd = tmp_path / f"run{run}"
        cwd.mkdir()
        res = run_ecos(ssp, stop_time=sc.t_end, step_size=sc.h, cwd=cwd, parameter_set="scenario")
        assert res.returncode == 0, (run, res.returncode, res.stderr[-2000:])
        assert "free()" not in res.stderr and "Fatal" not in res.stderr, (run, res.stderr[-2000:])
        out = read_ecos_csv(cwd / "exp2.csv")
        n = len(out["time"])
        assert n >= sc.n_steps                    # ecos may stop one step short of stopTime
        np.testing.assert_allclose(out["time"], ours["time"][:n], rtol=0, atol=1e-9)
        for col in [f"plant.{v}[{i}]" for v in ("p", "q", "qd") for i in (1, 2, 3)]:
            # ecos is a Jacobi master; its CSV prints 6 decimals of the same numbers
            np.testing.assert_allclose(out[col], ours[col][:n], rtol=0, atol=CSV_HALF_UNIT, err_msg=f"{run} {col}")


@pytest.mark.parametrize("name, payload", [("exp2-integral", "weight"), ("exp1", "mass")])
def test_ecos_runs_the_closed_loop_from_an_ssp_file(ecos, fmus, tmp_path, name, payload):
    sc = build_scenario(name, payload)
    ssp = write_ssp(tmp_path / f"{name}.ssp", name, {i: fmus[n] for i, n in COMPONENTS.items()},
                    fmu_parameters(sc), 0.0, sc.t_end, loop_connections())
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


# ---------------------------------------------------------------------------- no environment at all
BARE = {"PATH": "/usr/bin:/bin"}        # a tool started from a desktop or a service (`env -i PATH=/usr/bin:/bin`)
FMPY_RUN = """
import json, sys
import fmpy
out = {}
for path in sys.argv[1:]:
    r = fmpy.simulate_fmu(path, stop_time=0.05, step_size=1e-3)
    out[path] = [list(map(float, row)) for row in r]
print(json.dumps(out))
"""
LIBCOSIM_RUN = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=1000000)
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
plant = ex.slave_index_from_instance_name("plant")
refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
rows = []
for _ in range(int(sys.argv[2])):
    assert ex.step()
    rows.append(obs.last_real_values(plant, [refs[f"p[{i}]"] for i in (1, 2, 3)]))
print(json.dumps(rows))
"""


def test_every_fmu_runs_in_fmpy_with_no_environment_and_gives_the_same_numbers(fmus):
    """Under ``env -i PATH=/usr/bin:/bin`` (where another CPython may come first on PATH) every FMU runs in
    FMPy and gives, to the bit, what it gives in the test's own environment."""
    paths = [str(p) for p in fmus.values()]
    res = subprocess.run([sys.executable, "-c", FMPY_RUN, *paths], env=BARE, capture_output=True, text=True,
                         timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    import json

    import fmpy

    bare = json.loads(res.stdout)
    for path in paths:
        here = [list(map(float, row)) for row in fmpy.simulate_fmu(path, stop_time=0.05, step_size=1e-3)]
        assert bare[path] == here, path


def test_every_fmu_runs_in_the_ecos_cli_with_no_environment(ecos, fmus, shim, tmp_path):
    """A native host: the FMU's C front starts the build's interpreter itself (PATH and the rest of the
    environment do not matter) and the process exits cleanly."""
    for name, fmu in fmus.items():
        cwd = tmp_path / name
        cwd.mkdir()
        res = run_ecos(fmu, stop_time=0.1, step_size=1e-3, cwd=cwd, env=BARE)
        assert res.returncode == 0, (name, res.returncode, res.stderr[-2000:])
        assert "Fatal" not in res.stderr and "No module named" not in res.stderr, (name, res.stderr[-2000:])
        out = read_ecos_csv(cwd / f"{name}.csv")
        assert out["time"][-1] == pytest.approx(0.1, abs=1.01e-3), name


def test_the_closed_loop_runs_in_libcosim_with_no_environment(fmus, tmp_path):
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        unavailable("libcosimpy is not installed")
    import json

    sc = build_scenario("exp2", "mass", {"t_end": 0.2})
    ssp = export_ssp(sc, tmp_path / "exp2.ssp", fmus)
    res = subprocess.run([sys.executable, "-c", LIBCOSIM_RUN, str(ssp), str(sc.n_steps)], env=BARE,
                         capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    theirs = np.array(json.loads(res.stdout))
    ours = simulate_fmus(sc, "jacobi")
    tip = np.column_stack([ours[f"plant.p[{i}]"] for i in (1, 2, 3)])
    np.testing.assert_allclose(theirs, tip[1:len(theirs) + 1], rtol=0, atol=1e-9)
