"""The FMI 3.0 C FMUs' win64 binaries (``build/fmus/fmi3/``): run under Wine by an FMI 3.0 host built with the
same cross compiler (``tests/fmi3_host.c``), each agrees with its linux64 binary driven by the same host, on the
settings and inputs the FMI 2.0 test gives each unit (``test_c_fmus.HOST``), arrays set whole."""
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from test_c_fmus import HOST, _float

from arm_app import build_c, build_fmi3

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
STEPS = 300


@pytest.fixture(scope="module")
def fmi3_fmus():
    return build_fmi3.ensure_built()


def _variables(md: Path) -> dict:
    """name -> (type tag, value reference, size, start values as text) of an FMI 3.0 model description."""
    out = {}
    for v in ET.parse(md).getroot().find("ModelVariables"):
        dims = v.findall("Dimension")
        size = 1
        for d in dims:
            size *= int(d.get("start"))
        out[v.get("name")] = (v.tag, v.get("valueReference"), size, (v.get("start") or "").split())
    return out


def host_args(md: Path, name: str) -> list[str]:
    """:data:`test_c_fmus.HOST`'s settings of ``name`` as FMI 3.0 calls: an element's setting makes the whole
    array (its other elements at their start values), the ramps of an array's elements one ``u:`` argument."""
    vs = _variables(md)
    settings, outputs = HOST[name]
    arrays: dict[str, list] = {}
    ramps: dict[str, list] = {}
    args = []
    for arg in settings:
        kind, _, rest = arg.partition(":")
        if kind == "in":
            base = rest.split(",")[0].partition("[")[0]
            args.append(f"in:{vs[base][1]}*{vs[base][2]}")
            continue
        var, _, value = rest.partition("=")
        base, _, index = var.partition("[")
        tag, vr, size, start = vs[base]
        if kind == "u":
            ramps.setdefault(base, [None] * size)[int(index[:-1]) - 1 if index else 0] = value
            continue
        if base not in arrays:
            arrays[base] = [("1" if s == "true" else "0" if s == "false" else s) for s in start]
        arrays[base][int(index[:-1]) - 1 if index else 0] = value
    for base, values in arrays.items():
        tag, vr, _, _ = vs[base]
        kind = {"Float64": "r", "Int32": "i", "Boolean": "b"}[tag]
        args.append(f"{kind}:{vr}={','.join(values)}")
    for base, values in ramps.items():
        assert None not in values, (base, values)
        args.append(f"u:{vs[base][1]}={','.join(values)}")
    seen = []
    for n in outputs:
        base = n.partition("[")[0]
        if base not in seen:
            seen.append(base)
    # the host prints every element of each output array, in order
    args.append("out:" + ",".join(f"{vs[b][1]}*{vs[b][2]}" for b in seen))
    return args


def _host(compiler: str, include: Path, out: Path) -> Path:
    libs = [] if out.suffix == ".exe" else ["-ldl"]
    subprocess.run([compiler, "-O2", "-Wall", "-Werror", f"-I{include}", "-o", str(out),
                    str(ROOT / "tests" / "fmi3_host.c"), *libs], check=True, capture_output=True, text=True)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(build_c.C_FMUS))
def test_the_fmi3_win64_binary_under_wine_agrees_with_linux64(fmi3_fmus, tmp_path, name):
    wine = shutil.which("wine")
    if build_c.mingw() is None or wine is None:
        pytest.skip("mingw-w64 or Wine is not installed (.ci/run installs both)")
    d = tmp_path / "fmu"
    zipfile.ZipFile(fmi3_fmus[name]).extractall(d)
    md = d / "modelDescription.xml"
    token = ET.parse(md).getroot().get("instantiationToken")
    args = host_args(md, name)
    linux = _host(shutil.which("cc") or shutil.which("gcc"), d / "sources", tmp_path / "host")
    res = subprocess.run([str(linux), str(d / "binaries" / "x86_64-linux" / f"{name}.so"), token,
                          str(d / "resources") + "/", str(STEPS), repr(H), *args], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    x_rows = res.stdout.split("\n")[:STEPS]
    exe = _host(build_c.mingw(), d / "sources", tmp_path / "host.exe")
    win = "Z:" + str(d).replace("/", "\\")
    res = subprocess.run([wine, str(exe), win + f"\\binaries\\x86_64-windows\\{name}.dll", token,
                          win + "\\resources\\", str(STEPS), repr(H), *args], capture_output=True, text=True,
                         timeout=300, env={"WINEDEBUG": "-all", "HOME": str(Path.home()), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stderr[-2000:]
    w_rows = res.stdout.replace("\r", "").split("\n")[:STEPS]
    k = len(x_rows[0].split())
    assert len(w_rows) == len(x_rows) == STEPS and all(len(r.split()) == k for r in w_rows + x_rows)
    x = [_float(v) for r in x_rows for v in r.split()]
    w = [_float(v) for r in w_rows for v in r.split()]
    assert len(set(x)) > STEPS                           # the outputs move
    # the same bound as the FMI 2.0 binaries' (test_c_fmus): the platform's libm may round sin, cos, acos, atan2,
    # pow differently in the last bit, and the law's conditioning amplifies that; a formula that differs is >= 1e-8
    scale = [max(abs(v) for v in x[j::k]) or 1.0 for j in range(k)]
    worst = max((abs(a - b) / scale[i % k] for i, (a, b) in enumerate(zip(w, x)) if a != b), default=0.0)
    assert worst <= 1e-12, worst
