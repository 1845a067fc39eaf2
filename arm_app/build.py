"""The arm's pythonfmu FMUs (used by ``build_fmus.py``, the tests and the CLI): :data:`FMUS` (each with the project
packages its slave imports, read from the imports), :func:`build` and :func:`ensure_built` (a rebuild only when
the hash of its sources changed) and :func:`finish`, which gives an FMU the C front for native hosts
(``fmu_common/c/fmi2Functions.c`` with ``backend_pythonfmu.c``) and the list of its third-party package
directories. Why and how: ``docs/export.md``.

Imports: :mod:`fmu_common`, :mod:`cosim.native`, :mod:`arm_app.build_c`, :mod:`arm_app.build_fmi3`, pythonfmu.
"""
from __future__ import annotations

import functools
import hashlib
import shutil
import site
import sys
import tempfile
import warnings
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

from fmu_common import cfmu
from fmu_common.files import atomic_write
from fmu_common.toolchain import compiler_candidates, find_compiler, run

from cosim.native import NativeHostUnavailable, libpython

from . import build_c, build_fmi3
from .build_c import ARM_FMUS, ARMS_DIR, DESCRIBED  # noqa: F401  ARMS_DIR: the descriptions, for users of build

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "fmus"

PROJECT_PACKAGES = ("fmu_common", "fmu_plant", "fmu_controller", "fmu_trajectory")   # what an FMU may bundle


def imported_packages(package: str) -> set[str]:
    """The project packages (:data:`PROJECT_PACKAGES`) that ``package``'s modules import, read from their source
    (every ``import`` and ``from ... import``, also inside functions)."""
    import ast

    out = set()
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return (out & set(PROJECT_PACKAGES)) - {package}


def bundled_packages(script: str) -> tuple[str, ...]:
    """The project packages an FMU whose slave is ``script`` bundles: the script's package and every project
    package it imports, transitively (none by hand, none it does not need)."""
    todo, found = [Path(script).parts[0]], set()
    while todo:
        pkg = todo.pop()
        if pkg not in found:
            found.add(pkg)
            todo += sorted(imported_packages(pkg))
    return tuple(p for p in PROJECT_PACKAGES if p in found)


# FMU name -> (slave script, project packages it bundles)
FMUS = {name: (script, bundled_packages(script)) for name, script in (
    ("ArmPlant", "fmu_plant/arm_plant_slave.py"),
    ("TaskSpaceController", "fmu_controller/task_space_controller_slave.py"),
    ("TaskTrajectory", "fmu_trajectory/task_trajectory_slave.py"),
    ("JointPidController", "fmu_controller/joint_pid_controller_slave.py"))}
# third-party modules every FMU imports (OPTIONAL adds its own)
THIRD_PARTY = ("numpy",)
# FMUs built only where their host needs are met (module that must be importable)
OPTIONAL = {
    "PinocchioArmPlant": (("fmu_plant/pinocchio_plant_slave.py",
                           bundled_packages("fmu_plant/pinocchio_plant_slave.py")), "pinocchio"),
}
FMUS.update({name: spec for name, (spec, _) in OPTIONAL.items()})
CORE = ("ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController")
# the FMUs of the arms described as data (build_c.DESCRIBED: per fmu_plant/arms/<arm>.toml its plant, its
# controller and its trajectory, each from one template)
FMUS.update({name: (spec.script, bundled_packages(spec.script)) for name, spec in DESCRIBED.items()})
# the C front of a Python FMU: the glue and pythonfmu's backend (fmu_common/c)
FRONT_SOURCES = tuple(cfmu.C_DIR / n for n in ("fmi2Functions.c", "glue_common.c", "backend_pythonfmu.c"))
FRONT_HEADERS = tuple(cfmu.C_DIR / n for n in ("glue.h", "glue_common.h"))
# FMUs that carry compiled code, and the module whose KERNELS they ship (fmu_plant.kernel.shipped_files)
KERNEL_FMUS = {"ArmPlant": "fmu_plant.kernel", "TaskSpaceController": "fmu_controller.law_kernel"}
SITE_DIRS = "resources/fmu_common/site_dirs.txt"


def available() -> list[str]:
    """The FMUs this machine can build and run: the core ones, the described arms' FMUs, and the optional ones
    whose module imports."""
    import importlib.util

    names = [*CORE, *DESCRIBED]
    for name, (_, module) in OPTIONAL.items():
        if importlib.util.find_spec(module) is not None:
            names.append(name)
    return names


OPTIONS = build_c.OPTIONS   # the capability flags of the model description (build_c writes the same for C FMUs)


def _sources(packages) -> list[Path]:
    """What the packages ship: their Python modules and their data (the arm descriptions, ``*.toml``)."""
    files = []
    for pkg in packages:
        files += sorted(p for p in (ROOT / pkg).rglob("*") if p.suffix in (".py", ".toml")
                        and "__pycache__" not in p.parts)
    return files


def script_text(name: str) -> str:
    """The slave script of FMU ``name``: its file, or for a described arm's FMU (:data:`DESCRIBED`) the template
    with the arm and the class name set."""
    script = FMUS[name][0]
    text = (ROOT / script).read_text()
    if name not in DESCRIBED:
        return text
    spec = DESCRIBED[name]
    head = f"class {spec.template}(Fmi2Slave):"
    if text.count(head) != 1 or text.count('"@ARM@"') != 1:
        raise ValueError(f"{script} does not define {head!r} and ARM = \"@ARM@\" once")
    arm = spec.arm
    if spec.axes:                         # the arm's task axes, written into the script (it imports no arm)
        if text.count('"@AXES@"') != 1:
            raise ValueError(f"{script} does not define AXES = \"@AXES@\" once")
        text = text.replace('"@AXES@"', repr(spec.argument()))
        if text.count('"@START@"') != 1:
            raise ValueError(f"{script} does not define START = \"@START@\" once")
        text = text.replace('"@START@"', repr(spec.start()))
    return (text.replace(head, f"class {name}(Fmi2Slave):").replace('"@ARM@"', repr(arm))
            .replace("@DESCRIPTION@", f"{spec.what} of the arm {arm} (fmu_plant/arms/{arm}.toml)"
                     + ("; torque-saturated, RK4" if name in ARM_FMUS else "")))


def source_digest(name: str) -> str:
    """Hash of everything an FMU is built from (its slave, packages, this script and :mod:`.build_c`, which holds
    the :data:`OPTIONS`)."""
    script, packages = FMUS[name]
    h = hashlib.sha256()
    h.update(script_text(name).encode())
    builders = [Path(__file__).resolve(), Path(build_c.__file__).resolve()]
    for f in [ROOT / script, *builders, *FRONT_SOURCES, *FRONT_HEADERS, *_sources(packages)]:
        h.update(str(f.relative_to(ROOT)).encode())
        h.update(f.read_bytes())
    import pythonfmu
    h.update(pythonfmu.__version__.encode())
    tools = native_tools()
    for part in (*site_dirs(name), *(tools.compiler or ("no compiler",)), tools.patchelf or "no patchelf"):
        h.update(part.encode())
    return h.hexdigest()


@dataclass(frozen=True)
class NativeTools:
    """What :func:`finish` needs to put the C front in place; ``missing`` says why it cannot ('' if it can)."""

    compiler: tuple[str, ...] | None
    patchelf: str | None
    libpython: Path | None
    missing: str

    @property
    def shim(self) -> bool:
        return not self.missing


def native_tools() -> NativeTools:
    """The C compiler (``$CC`` if set, else the first found of Python's own, ``cc``), patchelf, libpython and
    CPython's headers (``Python.h``) and FMI's (FMPy ships them)."""
    wanted = compiler_candidates()
    compiler = find_compiler(wanted)
    patchelf = shutil.which("patchelf") or shutil.which("patchelf", path=str(Path(sys.executable).parent))
    try:
        lib, missing = libpython(), ""
    except NativeHostUnavailable as exc:
        lib, missing = None, str(exc)
    if compiler is None:
        missing = f"no C compiler ({' or '.join(wanted)} not found)"
    elif patchelf is None:
        missing = "no patchelf (pip install patchelf)"
    elif not missing and not (python_include() / "Python.h").is_file():
        missing = f"no Python.h in {python_include()} (CPython's development headers)"
    elif not missing and not (fmi_include() / "fmi2Functions.h").is_file():
        missing = f"no fmi2Functions.h in {fmi_include()}"
    return NativeTools(compiler, patchelf, lib, missing)


def python_include() -> Path:
    """Where this interpreter's ``Python.h`` is."""
    import sysconfig

    return Path(sysconfig.get_paths()["include"])


def fmi_include() -> Path:
    """The FMI 2.0 headers (``fmi2Functions.h``): those FMPy ships."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


class ShimError(RuntimeError):
    """A step of building the loader shim failed (the message names the command and its error)."""


def host_needs(missing: str) -> str:
    """What a non-Python host needs to run FMUs built without the shim, because of ``missing``."""
    return (f"FMUs built without the native shim: {missing}.\n"
            "A non-Python host (ecos, fmuCheck, ...) must then preload libpython, and may abort at exit "
            "(pythonfmu 0.7's double release; docs/export.md):\n"
            f"export LD_PRELOAD={libpython()}\n"
            "The FMUs add their package directories themselves; `python -m cosim native-env` prints a "
            "PYTHONPATH that holds them all as well.\n")


def modules(name: str) -> tuple[str, ...]:
    """The third-party modules FMU ``name`` imports."""
    return THIRD_PARTY + tuple(module for n, (_, module) in OPTIONAL.items() if n == name)


def site_dirs(name: str) -> list[str]:
    """Where FMU ``name``'s packages live on this machine: the directory of each of its third-party
    modules that imports here, then this interpreter's site directories."""
    import importlib.util

    dirs = []
    for module in modules(name):
        spec = importlib.util.find_spec(module)
        if spec is not None and spec.origin:
            dirs.append(str(Path(spec.origin).resolve().parents[1]))
    user = [site.getusersitepackages()] if site.ENABLE_USER_SITE else []
    dirs += [d for d in (*site.getsitepackages(), *user) if Path(d).is_dir()]
    return list(dict.fromkeys(dirs))


def fmu_site_dirs() -> dict[str, list[str]]:
    """Each FMU this machine builds (:func:`available`) and the directories its third-party packages live in."""
    return {name: site_dirs(name) for name in available()}


def finish(fmu: Path, name: str, tools: NativeTools | None = None) -> NativeTools:
    """Prepare the FMU that pythonfmu wrote at ``fmu`` for native hosts (in place); return the tools used.

    Writes the site directories of FMU ``name`` (:func:`site_dirs`) into the
    FMU, the compiled code into :data:`KERNEL_FMUS` and :data:`ARM_FMUS` where ``tools.compiler``,
    and, when ``tools.shim``, puts the C front (the glue and
    ``fmu_common/c/backend_pythonfmu.c``) in front of pythonfmu's Linux library.
    If the front does not build, the FMU keeps pythonfmu's library, a
    :class:`RuntimeWarning` says why, and the returned tools' ``missing`` too.
    """
    tools = native_tools() if tools is None else tools
    with zipfile.ZipFile(fmu) as z:
        entries = {i.filename: z.read(i) for i in z.infolist()}
    libs = [n for n in entries if n.startswith("binaries/linux64/") and n.endswith(".so")]
    if len(libs) != 1:
        raise RuntimeError(f"{fmu}: expected one binaries/linux64/*.so, found {libs}")
    entries[SITE_DIRS] = "".join(f"{d}\n" for d in site_dirs(name)).encode()
    for n in [n for n in entries if n.startswith("resources/fmu_common/c/")]:
        del entries[n]                    # the C sources are compiled into the front, not run from resources
    if name in KERNEL_FMUS and tools.compiler:
        entries.update(_kernel(fmu, KERNEL_FMUS[name], tools.compiler))
    elif name in DESCRIBED and not DESCRIBED[name].axes and tools.compiler:  # the chain's kernels of its n
        from fmu_plant.chain import load_description

        module, sources = _described_kernels(name, load_description(DESCRIBED[name].arm).n)
        entries.update(_kernel(fmu, module, tools.compiler, sources))
    if tools.shim:
        try:
            entries.update(_shim(libs[0], entries, name, tools))
        except ShimError as exc:
            tools = replace(tools, missing=f"the loader shim did not build: {exc}")
            warnings.warn(f"{fmu.name}: {tools.missing}", RuntimeWarning, stacklevel=2)
    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for arcname, data in entries.items():
                z.writestr(arcname, data)

    atomic_write(fmu, write)
    return tools


def _described_kernels(name: str, n: int) -> tuple[str, tuple]:
    """The module and the kernels a described arm's FMU ``name`` ships for its chain of ``n`` joints: the plant's
    dynamics, or the controller's law (both ``feedforward`` values)."""
    if name in ARM_FMUS:
        from fmu_plant.chain_kernel import kernels

        return "fmu_plant.chain_kernel", kernels(n)
    import functools

    from fmu_controller.law_kernel import law_source

    return "fmu_controller.law_kernel", tuple(functools.partial(law_source, ff, n) for ff in (False, True))


def _kernel(fmu: Path, module: str, compiler, sources=None) -> dict[str, bytes]:
    """The compiled code of ``module``'s ``KERNELS`` (or of ``sources``) for the FMU's resources; none (and a
    RuntimeWarning) if it does not build."""
    import importlib

    from fmu_plant.kernel import KernelBuildError, shipped_files

    try:
        files = shipped_files(importlib.import_module(module).KERNELS if sources is None else sources, compiler)
        return {f"resources/{path}": data for path, data in files.items()}
    except KernelBuildError as exc:
        warnings.warn(f"{fmu.name}: the compiled code of {module} did not build (the FMU computes in Python): {exc}",
                      RuntimeWarning, stacklevel=3)
        return {}


def carries_shim(fmu: Path) -> bool:
    """Whether the FMU's Linux library is the C front (pythonfmu's beside it as ``<model>_pythonfmu.so``)."""
    with zipfile.ZipFile(fmu) as z:
        return any(n.startswith("binaries/linux64/") and n.endswith("_pythonfmu.so") for n in z.namelist())


def _shim(arcname: str, entries: dict[str, bytes], name: str, tools: NativeTools) -> dict[str, bytes]:
    """The C front as ``arcname``, pythonfmu's library beside it as ``<model>_pythonfmu.so``, and the
    resource marker by which the glue knows the FMU's own resources."""
    from xml.etree.ElementTree import fromstring

    model = Path(arcname).stem
    real = f"{model}_pythonfmu.so"
    root = fromstring(entries["modelDescription.xml"])
    guid = root.get("guid")
    module = entries["resources/slavemodule.txt"].decode().splitlines()[0].strip()
    cvars = cfmu.c_variables(root, slave_class(name).VARIABLES)
    with tempfile.TemporaryDirectory(prefix="front_") as d:
        front = Path(d) / f"{model}.so"
        (Path(d) / "config.h").write_text(cfmu.config_h(model, guid, cvars, backend="pythonfmu_backend"))
        (Path(d) / "pyfront.h").write_text(pyfront_h(model, module, _soname(tools.libpython, tools.patchelf)))
        _run([*tools.compiler, "-shared", "-fPIC", "-O2", "-Wall", "-fvisibility=hidden", "-I", d,
              "-I", str(cfmu.C_DIR), "-I", str(fmi_include()), "-I", str(python_include()),
              *map(str, FRONT_SOURCES), "-o", str(front), "-Wl,--no-as-needed", str(tools.libpython),
              "-ldl", "-lm", "-lpthread", "-Wl,-z,nodelete", "-Wl,--enable-new-dtags",
              f"-Wl,-rpath,{tools.libpython.parent}"])
        return {arcname: front.read_bytes(), str(Path(arcname).with_name(real)): entries[arcname],
                f"resources/{cfmu.resource_marker(guid)}": f"{guid}\n".encode()}


def slave_class(name: str):
    """The slave class of FMU ``name`` (imported from its script's module)."""
    import importlib

    if name in DESCRIBED:                 # the template's class for this arm
        return arm_slave_class(name)
    script = FMUS[name][0]
    return getattr(importlib.import_module(script.removesuffix(".py").replace("/", ".")), name)


@functools.cache
def arm_slave_class(name: str):
    """The slave class of the described arm's FMU ``name`` (:data:`DESCRIBED`: the template's, for its arm)."""
    import importlib

    spec = DESCRIBED[name]
    module, _, function = spec.factory.partition(":")
    factory = getattr(importlib.import_module(module), function)
    return type(name, (factory(*spec.factory_arguments()),), {"__module__": module})


def pyfront_h(model: str, module: str, libpython_soname: str) -> str:
    """``pyfront.h`` of ``backend_pythonfmu.c``: the FMU's model identifier and slave module, and this
    interpreter's home, program, standard library and libpython."""
    import sysconfig

    c = cfmu.c_string
    defs = {"PYFRONT_MODEL": model, "PYFRONT_MODULE": module, "PYFRONT_LIBPYTHON": libpython_soname,
            "PYFRONT_HOME": sys.base_prefix, "PYFRONT_PROGRAM": getattr(sys, "_base_executable", sys.executable),
            "PYFRONT_STDLIB": sysconfig.get_paths()["stdlib"]}
    return ("/* pyfront.h: written by arm_app/build.py for backend_pythonfmu.c; do not edit. */\n"
            + "".join(f"#define {k} {c(v)}\n" for k, v in defs.items()))


def _soname(library: Path, patchelf: str) -> str:
    return _run([patchelf, "--print-soname", str(library)]).strip() or library.name


def _run(cmd) -> str:
    return run(cmd, ShimError)


def build(name: str, out: Path = OUT) -> Path:
    """Build one FMU (always) and write its source digest beside it."""
    from pythonfmu.builder import FmuBuilder

    script, packages = FMUS[name]
    out.mkdir(parents=True, exist_ok=True)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    pkgs = [ROOT / p for p in packages]
    if name in DESCRIBED:                 # the template written for this arm, under a file name of its own
        with tempfile.TemporaryDirectory(prefix="arm_") as d:
            src = Path(d) / f"{name.lower()}_slave.py"
            src.write_text(script_text(name))
            path = Path(FmuBuilder.build_FMU(src, dest=out, project_files=pkgs, **OPTIONS))
    else:
        path = Path(FmuBuilder.build_FMU(ROOT / script, dest=out, project_files=pkgs, **OPTIONS))
    finish(path, name)
    (out / f"{name}.sha256").write_text(source_digest(name))
    return path


def is_current(name: str, out: Path = OUT) -> bool:
    fmu, stamp = out / f"{name}.fmu", out / f"{name}.sha256"
    return fmu.exists() and stamp.exists() and stamp.read_text() == source_digest(name)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the FMUs that are missing or out of date (default: all :func:`available`); return their paths.
    The C FMUs of these names (:mod:`arm_app.build_c`) are brought up to date in ``out/c`` as well, and their FMI 3.0
    versions (:mod:`arm_app.build_fmi3`) in ``out/fmi3``."""
    names = available() if names is None else list(names)
    built = {n: (out / f"{n}.fmu") if is_current(n, out) else build(n, out) for n in names}
    build_c.ensure_built(out / "c", [n for n in names if n in build_c.C_FMUS])
    build_fmi3.ensure_built(out / "fmi3", [n for n in names if n in build_fmi3.C_FMUS])
    return built


def validate(paths) -> dict[str, list[str]]:
    from fmpy.validation import validate_fmu

    return {Path(p).stem: validate_fmu(str(p)) for p in paths}


def build_variant(name: str, identifier: str, out: Path) -> Path:
    """Build FMU ``name`` again under another model identifier (a second FMU of the same interface).

    The variant's slave script is the original with the class renamed, under a
    distinct file name (pythonfmu issue #228).
    """
    import re
    import tempfile

    from pythonfmu.builder import FmuBuilder

    if not re.fullmatch(r"[A-Za-z_]\w*", identifier):
        raise ValueError(f"model identifier must be a Python identifier, got {identifier!r}")
    script, packages = FMUS[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    original = script_text(name)
    head = f"class {name}(Fmi2Slave):"
    if original.count(head) != 1:
        raise ValueError(f"{script} does not define {head!r} once")
    with tempfile.TemporaryDirectory(prefix="variant_") as d:
        # a full copy of the slave script with the class renamed: a script that only
        # subclassed the imported class crashed pythonfmu 0.7 when the FMU was
        # instantiated a second time in one process (its module was freed in sys.modules)
        src = Path(d) / f"{identifier.lower()}_variant_slave.py"
        src.write_text(original.replace(head, f"class {identifier}(Fmi2Slave):"))
        pkgs = [ROOT / p for p in packages]
        path = Path(FmuBuilder.build_FMU(src, dest=out, project_files=pkgs, **OPTIONS))
    finish(path, name)
    return path
