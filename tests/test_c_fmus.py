"""The Python-free C FMUs (``build/fmus/c/<name>.fmu``, :mod:`arm_app.build_c`): the C ArmPlant gives the same
bits as the pythonfmu ArmPlant.fmu; every C FMU has the variables of its pythonfmu unit (the closed loops
through them: ``tests/test_c_units.py``) and binaries that need only the C library and libm; the C ArmPlant's
FMU states round-trip to the bit; every C FMU's binary rebuilt from its own sources gives the same bits, and its
win64 binary, run under Wine by a host built with the same cross compiler, agrees with its linux64 binary."""
import math
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from arm_app import build_c
from fmu_plant.arm import ArmModel
from fmu_plant.parameters import PlantConfig

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2, 3)]
H = 1e-3
CASES = {
    "defaults": ({}, 1.0),
    # a payload as weight with friction, 3 sub-steps and torques beyond tau_max
    "weight_friction_substeps_saturated": ({"m_load": 7.5, "load_model": 2, "friction[1]": 0.5,
                                            "friction[2]": 0.8, "friction[3]": 0.3, "substeps": 3,
                                            "tau_max[1]": 60.0, "tau_max[2]": 80.0, "tau_max[3]": 40.0}, 4.0),
    "mass_12kg": ({"m_load": 12.0, "load_model": 1}, 1.0),
    # a rigid payload: centre of mass off the tip and off the link's axis, its own inertia and product of inertia
    "rigid_payload": ({"m_load": 9.0, "load_model": 1, "load_com[1]": 0.12, "load_com[3]": -0.07,
                       "load_inertia[1]": 0.05, "load_inertia[2]": 0.09, "load_inertia[3]": 0.07,
                       "load_inertia_xz": 0.01}, 1.0),
    "rigid_payload_weight": ({"m_load": 9.0, "load_model": 2, "load_com[1]": 0.12, "load_com[3]": -0.07,
                              "load_inertia[1]": 0.05, "load_inertia[2]": 0.09, "load_inertia[3]": 0.07}, 1.0),
}


@pytest.fixture(scope="module")
def c_fmus(fmus):
    return build_c.ensure_built()


@pytest.fixture(scope="module")
def c_fmu(c_fmus):
    return c_fmus["ArmPlant"]


def torque(n: int, scale: float) -> list[float]:
    """A deterministic torque command that moves every joint (and, scaled, saturates)."""
    t = n * H
    return [scale * 30.0 * math.sin(2.1 * t), scale * (400.0 + 25.0 * math.sin(3.3 * t)),
            scale * (90.0 + 20.0 * math.cos(1.7 * t))]


class Slave:
    """One FMPy instance of an FMU, initialised with ``params``."""

    def __init__(self, path: Path, tmp: Path, params: dict, name: str = "inst"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=str(tmp / f"{path.parent.name}_{path.stem}_{name}"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            if isinstance(v, str):
                self.fmu.setString([self.vr[k]], [v])
            elif isinstance(v, int):
                self.fmu.setInteger([self.vr[k]], [v])
            else:
                self.fmu.setReal([self.vr[k]], [v])
        self.fmu.exitInitializationMode()
        self.out = [self.vr[n] for n in OUTPUTS]
        self.tau = [self.vr[f"tau[{i}]"] for i in (1, 2, 3)]
        self.t = 0.0

    def run(self, n0: int, steps: int, scale: float) -> list[list[float]]:
        rows = []
        for n in range(n0, n0 + steps):
            self.fmu.setReal(self.tau, torque(n, scale))
            self.fmu.doStep(n * H, H)
            rows.append(self.fmu.getReal(self.out))
        return rows

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_c_plant_gives_the_bits_of_the_pythonfmu_plant(fmus, c_fmu, tmp_path, case):
    params, scale = CASES[case]
    c, py = Slave(c_fmu, tmp_path, params), Slave(fmus["ArmPlant"], tmp_path, params)
    start_c, start_py = c.fmu.getReal(c.out), py.fmu.getReal(py.out)
    a, b = c.run(0, 4000, scale), py.run(0, 4000, scale)
    c.free()
    py.free()
    assert start_c == start_py
    assert sum(x != y for ra, rb in zip(a, b) for x, y in zip(ra, rb)) == 0
    assert a == b                                       # 48,000 values, ==
    assert max(abs(r[3] - a[0][3]) for r in a) > 0.1    # the arm moved
    if "saturated" in case:
        assert torque(0, scale)[1] > params["tau_max[2]"]


def test_fmu_states_round_trip_to_the_bit(c_fmu, tmp_path):
    params, scale = CASES["weight_friction_substeps_saturated"]
    s = Slave(c_fmu, tmp_path, params)
    s.run(0, 1000, scale)
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    first = s.run(1000, 500, scale)
    s.fmu.setFMUstate(state)
    again = s.run(1000, 500, scale)
    restored = s.fmu.deSerializeFMUstate(blob)
    s.fmu.setFMUstate(restored)
    third = s.run(1000, 500, scale)
    s.fmu.freeFMUstate(state)
    s.fmu.freeFMUstate(restored)
    # into another instance, made from other parameters: the state carries them
    other = Slave(c_fmu, tmp_path, {}, name="other")
    theirs = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(theirs)
    fourth = other.run(1000, 500, scale)
    other.fmu.freeFMUstate(theirs)
    s.free()
    other.free()
    assert first == again == third == fourth


@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_the_model_description_has_the_variables_of_the_pythonfmu_unit(fmus, c_fmus, name):
    from fmpy.validation import validate_fmu

    def variables(path):
        root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
        return root, [(sv.attrib, sv[0].tag, sv[0].attrib) for sv in root.find("ModelVariables")]

    c_fmu = c_fmus[name]
    c_root, c_vars = variables(c_fmu)
    py_root, py_vars = variables(fmus[name])
    assert c_vars == py_vars and len(c_vars) == {"ArmPlant": 58, "TaskTrajectory": 26, "TaskSpaceController": 88,
                                                 "JointPidController": 83, "Planar2Plant": 37,
                                                 "Planar2Controller": 57, "Planar2Trajectory": 23}[name]
    for tag in ("UnitDefinitions", "ModelStructure", "DefaultExperiment"):
        assert ET.tostring(c_root.find(tag)).split() == ET.tostring(py_root.find(tag)).split()
    assert c_root.get("guid") != py_root.get("guid")
    cs = c_root.find("CoSimulation")
    assert (cs.get("needsExecutionTool"), cs.get("canGetAndSetFMUstate"), cs.get("canSerializeFMUstate")) == \
        ("false", "true", "true")
    names = zipfile.ZipFile(c_fmu).namelist()
    assert sorted(f.get("name") for f in cs.find("SourceFiles")) == \
        sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    assert validate_fmu(str(c_fmu)) == []


def _binary(fmu: Path, arc: str, tmp: Path) -> Path:
    target = tmp / Path(arc).name
    target.write_bytes(zipfile.ZipFile(fmu).read(arc))
    return target


@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_the_linux64_binary_needs_only_libc_and_libm_and_exports_only_fmi2(c_fmus, tmp_path, name):
    if shutil.which("readelf") is None:
        pytest.skip("readelf (binutils) is not installed")
    so = _binary(c_fmus[name], f"binaries/linux64/{name}.so", tmp_path)
    dynamic = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
    assert needed == ["libc.so.6", "libm.so.6"]
    symbols = subprocess.run(["readelf", "--dyn-syms", "-W", str(so)], capture_output=True, text=True,
                             check=True).stdout
    exported = {line.split()[-1] for line in symbols.splitlines()
                if " GLOBAL " in line and " DEFAULT " in line and " UND " not in line}
    assert exported and all(s.startswith("fmi2") for s in exported), sorted(exported)
    assert len(exported) == 34                      # every function of fmi2Functions.h


@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_the_win64_binary_imports_only_system_dlls(c_fmus, tmp_path, name):
    c_fmu = c_fmus[name]
    if f"binaries/win64/{name}.dll" not in zipfile.ZipFile(c_fmu).namelist():
        pytest.skip(f"no win64 binary: {build_c.MINGW} is not installed")
    if shutil.which("objdump") is None:
        pytest.skip("objdump (binutils) is not installed")
    dll = _binary(c_fmu, f"binaries/win64/{name}.dll", tmp_path)
    dump = subprocess.run(["objdump", "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    dlls = sorted({line.split(":")[1].strip().lower() for line in dump.splitlines() if "DLL Name:" in line})
    assert dlls and set(dlls) <= {"kernel32.dll", "msvcrt.dll"} | {d for d in dlls if d.startswith("api-ms-win-crt")}


# what the C host sets on each unit: parameters (r:, i:, b:) and inputs as ramps (u:VR=A,B: A + B (n % 97)) near
# the arm's start pose, where every unit computes (the plant's inputs: the host's own torque ramp, in:)
Q0 = PlantConfig().q0
TIP0 = tuple(float(v) for v in ArmModel(PlantConfig().arm).tip_position(Q0))
_LAW_INPUTS = [*(f"u:q[{i}]={Q0[i - 1]!r},1e-3" for i in (1, 2, 3)),
               *(f"u:qd[{i}]={0.01 * i!r},1e-3" for i in (1, 2, 3)),
               *(f"u:p_ref[{i}]={TIP0[i - 1]!r},1e-4" for i in (1, 2, 3)),
               *(f"u:v_ref[{i}]=0,1e-3" for i in (1, 2, 3)), *(f"u:a_ref[{i}]=0,1e-2" for i in (1, 2, 3))]
# the planar arm's controller about a regular pose, the reference near its tip
_PLANAR_INPUTS = ["u:q[1]=0.4,1e-3", "u:q[2]=1.3,-1e-3", "u:qd[1]=0.02,1e-3", "u:qd[2]=-0.01,1e-3",
                  "u:p_ref[1]=0.3961,1e-4", "u:p_ref[2]=0.6905,1e-4", "u:v_ref[1]=0,1e-3", "u:v_ref[2]=0,-1e-3",
                  "u:a_ref[1]=0,1e-2", "u:a_ref[2]=0,1e-2"]
HOST = {  # unit -> (settings and inputs, outputs)
    "ArmPlant": (["in:tau[1],tau[2],tau[3]", "i:substeps=3", "r:m_load=7.5", "i:load_model=2", "r:friction[2]=0.8"],
                 OUTPUTS),
    "Planar2Plant": (["in:tau[1],tau[2]", "i:substeps=3", "r:m_load=2.5", "i:load_model=2", "r:friction[2]=0.8"],
                     [f"{b}[{i}]" for b in ("q", "qd", "p", "v") for i in (1, 2)]),
    "TaskTrajectory": (["i:scenario=1"], [f"{b}[{i}]" for b in ("p_ref", "v_ref", "a_ref") for i in (1, 2, 3)]),
    "TaskSpaceController": (["b:integral[3]=1", "r:K_I[3]=-141", "r:nominal.m_load=5", *_LAW_INPUTS],
                            [f"{b}[{i}]" for b in ("tau", "e", "u") for i in (1, 2, 3)]),
    "JointPidController": (["i:law=2", "b:integral[2]=1", *_LAW_INPUTS],
                           [f"{b}[{i}]" for b in ("tau", "e", "q_ref") for i in (1, 2, 3)]),
    "Planar2Controller": (["b:integral[2]=1", "r:K_I[2]=-40", "r:nominal.m_load=0.5", *_PLANAR_INPUTS],
                          [f"{b}[{i}]" for b in ("tau", "e", "u") for i in (1, 2)]),
    "Planar2Trajectory": (["i:scenario=1"],
                          [f"{b}[{i}]" for b in ("p_ref", "v_ref", "a_ref") for i in (1, 2)]),
}


def _host_args(md_path: Path, name: str) -> list[str]:
    """The C host's arguments for unit ``name`` (:data:`HOST`), the variables' names as value references."""
    root = ET.parse(md_path).getroot()
    vr = {sv.get("name"): sv.get("valueReference") for sv in root.find("ModelVariables")}
    settings, outputs = HOST[name]
    args = []
    for arg in settings:
        kind, _, rest = arg.partition(":")
        if kind == "in":
            args.append("in:" + ",".join(vr[n] for n in rest.split(",")))
        else:
            var, _, value = rest.partition("=")
            args.append(f"{kind}:{vr[var]}={value}")
    return [*args, "out:" + ",".join(vr[n] for n in outputs)]


def _host(compiler: str, out: Path) -> Path:
    import fmpy

    include = Path(fmpy.__file__).parent / "c-code"
    libs = [] if out.suffix == ".exe" else ["-ldl"]
    subprocess.run([compiler, "-O2", "-Wall", f"-I{include}", "-o", str(out), str(ROOT / "tests" / "fmi2_host.c"),
                    *libs], check=True, capture_output=True, text=True)
    return out


def _linux_run(unzipped: Path, name: str, tmp: Path, steps: int) -> list[str]:
    host = tmp / "host"
    if not host.exists():
        _host(shutil.which("cc") or shutil.which("gcc"), host)
    guid = ET.parse(unzipped / "modelDescription.xml").getroot().get("guid")
    res = subprocess.run([str(host), str(unzipped / "binaries" / "linux64" / f"{name}.so"), guid,
                          (unzipped / "resources").as_uri(), str(steps), repr(H), "values",
                          *_host_args(unzipped / "modelDescription.xml", name)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout.split()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_the_win64_binary_under_wine_runs_and_agrees_with_linux64(c_fmus, tmp_path, name):
    wine = shutil.which("wine")
    if build_c.mingw() is None or wine is None:
        pytest.skip("mingw-w64 or Wine is not installed (.ci/run installs both)")
    d = tmp_path / "fmu"
    zipfile.ZipFile(c_fmus[name]).extractall(d)
    steps = 300
    linux = _linux_run(d, name, tmp_path, steps)
    exe = _host(build_c.mingw(), tmp_path / "host.exe")
    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    # the resources as Wine sees them: drive Z: is /
    uri = "file:///Z:" + (d / "resources").as_posix()
    res = subprocess.run([wine, str(exe), "Z:" + str(d / "binaries" / "win64" / f"{name}.dll").replace("/", "\\"),
                          guid, uri, str(steps), repr(H), "values", *_host_args(d / "modelDescription.xml", name)],
                         capture_output=True, text=True, timeout=300,
                         env={"WINEDEBUG": "-all", "HOME": str(Path.home()), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stderr[-2000:]
    windows = res.stdout.split()
    assert len(windows) == len(linux) == steps * len(HOST[name][1])
    w, x = [_float(v) for v in windows], [_float(v) for v in linux]
    assert len(set(x)) > steps                          # the outputs move
    # the arithmetic is the same IEEE 754 binary64; sin, cos, acos, atan2 and pow are the platform's C library's
    # (Wine's msvcrt on win64, glibc on linux64), which may round differently in the last bit, and the law's
    # conditioning amplifies that: measured at most 7.3e-15 of an output's largest value (the joint controller's
    # inverse kinematics), 0 for the trajectory and the task-space law. A formula that differs is 1e-8 or more.
    k = len(HOST[name][1])
    scale = [max(abs(v) for v in x[j::k]) for j in range(k)]
    worst = max(abs(a - b) / scale[i % k] for i, (a, b) in enumerate(zip(w, x)) if a != b) if w != x else 0.0
    assert worst <= 1e-12, worst


def _float(bits: str) -> float:
    """The double of the host's hexadecimal bits."""
    import struct

    return struct.unpack("<d", struct.pack("<Q", int(bits, 16)))[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_a_binary_rebuilt_from_the_fmus_sources_gives_the_same_bits(c_fmus, tmp_path, name):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    from fmpy.build import build_platform_binary

    from fmu_plant.cmodel import CFLAGS

    d = tmp_path / "fmu"
    zipfile.ZipFile(c_fmus[name]).extractall(d)
    shipped = _linux_run(d, name, tmp_path, 1000)
    so = d / "binaries" / "linux64" / f"{name}.so"
    so.unlink()
    flags = " ".join(f for f in CFLAGS if f not in ("-fPIC", "-O2", "-DNDEBUG"))
    (tmp_path / "cmake").mkdir()
    build_platform_binary(d, build_dir=tmp_path / "cmake", cmake_options={
        "CMAKE_C_FLAGS": flags, "CMAKE_C_STANDARD_LIBRARIES": "-lm"})
    assert so.is_file()
    assert len(set(shipped)) > 1000                     # the outputs move
    assert _linux_run(d, name, tmp_path, 1000) == shipped


def test_the_generic_build_takes_a_spec_alone(c_fmus, tmp_path):
    """fmu_common.build_cfmu builds from a CFmuSpec, without the arm's tables: the ArmPlant's spec under another
    name gives an FMU of that name with the arm's model.c, current after the build and rebuilt when its digest
    changes."""
    import dataclasses
    import warnings

    from fmu_common import build_cfmu

    spec = dataclasses.replace(build_c.c_spec("ArmPlant"), name="OtherPlant")
    assert "OtherPlant" not in build_c.C_FMUS
    assert not build_cfmu.is_current(build_cfmu.FMI2, spec, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)         # no win64 binary where mingw-w64 is missing
        fmu = build_cfmu.build_fmu(build_cfmu.FMI2, spec, tmp_path)
    assert fmu == tmp_path / "OtherPlant.fmu"
    with zipfile.ZipFile(fmu) as z, zipfile.ZipFile(c_fmus["ArmPlant"]) as arm:
        assert ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation").get("modelIdentifier") \
            == "OtherPlant"
        assert z.read("sources/model.c") == arm.read("sources/model.c")
        assert "binaries/linux64/OtherPlant.so" in z.namelist()
    assert build_cfmu.is_current(build_cfmu.FMI2, spec, tmp_path)
    stamp = tmp_path / "OtherPlant.sha256"
    stamp.write_text("0" * 64)
    assert not build_cfmu.is_current(build_cfmu.FMI2, spec, tmp_path)
