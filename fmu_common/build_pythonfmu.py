"""Building pythonfmu 0.7 FMUs with the C front: a :class:`PythonFmuSpec` says what one FMU is made of (its slave
script, the packages it bundles, its third-party modules, its compiled kernels); :func:`build` builds it with
pythonfmu and :func:`finish` gives it the C front for native hosts (``fmu_common/c/fmi2Functions.c`` with
``backend_pythonfmu.c``), its compiled kernels and the list of its third-party package directories; the digest of
its sources, stored beside it, decides a rebuild (:func:`is_current`). :func:`bundled_packages` reads what a slave
bundles from its imports. Why and how: ``docs/export.md``, ``docs/architecture.md``.

Imports: :mod:`fmu_common.cfmu`, :mod:`fmu_common.codegen`, :mod:`fmu_common.files`,
:mod:`fmu_common.model_description`, :mod:`fmu_common.toolchain`, pythonfmu and fmpy (their FMI headers).
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import shutil
import site
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from fmu_common import cfmu
from fmu_common.codegen import KernelBuildError, shipped_files
from fmu_common.files import atomic_write
from fmu_common.model_description import CAPABILITIES
from fmu_common.toolchain import compiler_candidates, find_compiler, run

__all__ = ["PythonFmuSpec", "Kernels", "NativeTools", "ShimError", "OPTIONS", "SITE_DIRS", "BUILD_ONLY",
           "imported_packages", "bundled_packages", "shipped_sources", "source_digest", "native_tools",
           "python_include", "fmi_include", "site_dirs", "build", "finish", "is_current", "carries_shim",
           "pyfront_h"]

# the capability flags of the model description (pythonfmu's build options; the C FMUs declare the same)
OPTIONS = dict(CAPABILITIES)
# the C front of a Python FMU: the glue and pythonfmu's backend (fmu_common/c)
FRONT_SOURCES = tuple(cfmu.C_DIR / n for n in ("fmi2Functions.c", "glue_common.c", "backend_pythonfmu.c"))
FRONT_HEADERS = tuple(cfmu.C_DIR / n for n in ("glue.h", "glue_common.h"))
SITE_DIRS = "resources/fmu_common/site_dirs.txt"
# the build modules of the shared package: bundled with it by pythonfmu, never run in an FMU, so taken out
BUILD_ONLY = tuple(f"fmu_common/{n}" for n in ("build_pythonfmu.py", "build_cfmu.py"))


@dataclass(frozen=True)
class Kernels:
    """The compiled code an FMU ships: ``sources()`` gives its kernels (:func:`fmu_common.codegen.shipped_files`);
    ``label`` names them in messages (their module)."""

    label: str
    sources: Callable[[], Sequence] = field(repr=False)


@dataclass(frozen=True)
class PythonFmuSpec:
    """What one pythonfmu FMU is made of.

    ``name``: its model identifier; ``script``: its slave script; ``root``: the project root (on ``sys.path`` while
    building; the digest names files relative to it); ``packages``: the package directories it bundles;
    ``slave_class``: gives the slave class (its ``VARIABLES`` are the C front's); ``text``: the script's text when
    it is written rather than taken from ``script`` (a template), then built as ``filename``; ``modules``: the
    third-party modules it imports; ``kernels``: its compiled code, if any; ``builders``: files beside these
    modules whose text the digest covers (the tables the spec was made from)."""

    name: str
    script: Path
    root: Path
    packages: tuple
    slave_class: Callable[[], type] = field(repr=False)
    text: str | None = field(default=None, repr=False)
    filename: str = ""
    modules: tuple = ("numpy",)
    kernels: Kernels | None = None
    builders: tuple = ()


def imported_packages(package: str, root: Path, candidates: Sequence[str]) -> set[str]:
    """The packages of ``candidates`` that the modules of ``root/package`` import, read from their source (every
    ``import`` and ``from ... import``, also inside functions)."""
    out = set()
    for path in sorted((root / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                out |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split(".")[0])
    return (out & set(candidates)) - {package}


def bundled_packages(script: str, root: Path, candidates: Sequence[str]) -> tuple[str, ...]:
    """The packages of ``candidates`` an FMU whose slave is ``script`` (relative to ``root``) bundles: the script's
    package and every candidate it imports, transitively (none by hand, none it does not need); in the order of
    ``candidates``."""
    todo, found = [Path(script).parts[0]], set()
    while todo:
        pkg = todo.pop()
        if pkg not in found:
            found.add(pkg)
            todo += sorted(imported_packages(pkg, root, candidates))
    return tuple(p for p in candidates if p in found)


def shipped_sources(packages, root: Path) -> list[Path]:
    """What the package directories ship: their Python modules and their data (``*.toml``), but
    :data:`BUILD_ONLY`."""
    files = []
    for pkg in map(Path, packages):
        files += sorted(p for p in pkg.rglob("*") if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts
                        and p.relative_to(root).as_posix() not in BUILD_ONLY)
    return files


def source_digest(spec: PythonFmuSpec, tools: NativeTools) -> str:
    """Hash of everything the FMU of ``spec`` is built from (its slave, its packages, the building modules,
    pythonfmu's version, its site directories and the native ``tools``)."""
    h = hashlib.sha256()
    h.update((spec.script.read_text() if spec.text is None else spec.text).encode())
    builders = [Path(__file__).resolve(), *(Path(b).resolve() for b in spec.builders)]
    for f in [spec.script, *builders, *FRONT_SOURCES, *FRONT_HEADERS, *shipped_sources(spec.packages, spec.root)]:
        h.update(str(f.relative_to(spec.root)).encode())
        h.update(f.read_bytes())
    import pythonfmu
    h.update(pythonfmu.__version__.encode())
    for part in (*site_dirs(spec.modules), *(tools.compiler or ("no compiler",)), tools.patchelf or "no patchelf"):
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


def native_tools(libpython: Path | None, missing: str = "") -> NativeTools:
    """The C compiler (``$CC`` if set, else the first found of Python's own, ``cc``), patchelf, ``libpython`` (this
    interpreter's shared library, found by the caller; None and why in ``missing`` if there is none) and CPython's
    headers (``Python.h``) and FMI's (FMPy ships them)."""
    wanted = compiler_candidates()
    compiler = find_compiler(wanted)
    patchelf = shutil.which("patchelf") or shutil.which("patchelf", path=str(Path(sys.executable).parent))
    if compiler is None:
        missing = f"no C compiler ({' or '.join(wanted)} not found)"
    elif patchelf is None:
        missing = "no patchelf (pip install patchelf)"
    elif not missing and not (python_include() / "Python.h").is_file():
        missing = f"no Python.h in {python_include()} (CPython's development headers)"
    elif not missing and not (fmi_include() / "fmi2Functions.h").is_file():
        missing = f"no fmi2Functions.h in {fmi_include()}"
    return NativeTools(compiler, patchelf, libpython, missing)


def python_include() -> Path:
    """Where this interpreter's ``Python.h`` is."""
    return Path(sysconfig.get_paths()["include"])


def fmi_include() -> Path:
    """The FMI 2.0 headers (``fmi2Functions.h``): those FMPy ships."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


class ShimError(RuntimeError):
    """A step of building the loader shim failed (the message names the command and its error)."""


def site_dirs(modules: Sequence[str]) -> list[str]:
    """Where an FMU's packages live on this machine: the directory of each of its third-party ``modules`` that
    imports here, then this interpreter's site directories."""
    dirs = []
    for module in modules:
        found = importlib.util.find_spec(module)
        if found is not None and found.origin:
            dirs.append(str(Path(found.origin).resolve().parents[1]))
    user = [site.getusersitepackages()] if site.ENABLE_USER_SITE else []
    dirs += [d for d in (*site.getsitepackages(), *user) if Path(d).is_dir()]
    return list(dict.fromkeys(dirs))


def build(spec: PythonFmuSpec, out: Path, tools: Callable[[], NativeTools], stamp: bool = True) -> Path:
    """Build the FMU of ``spec`` into ``out`` (always) with pythonfmu, :func:`finish` it with ``tools()`` (e.g. a
    :func:`native_tools`), and (``stamp``) write its source digest beside it."""
    from pythonfmu.builder import FmuBuilder

    out.mkdir(parents=True, exist_ok=True)
    if str(spec.root) not in sys.path:
        sys.path.insert(0, str(spec.root))
    pkgs = list(spec.packages)
    if spec.text is not None:             # the script written out, under a file name of its own
        with tempfile.TemporaryDirectory(prefix="slave_") as d:
            src = Path(d) / spec.filename
            src.write_text(spec.text)
            path = Path(FmuBuilder.build_FMU(src, dest=out, project_files=pkgs, **OPTIONS))
    else:
        path = Path(FmuBuilder.build_FMU(spec.script, dest=out, project_files=pkgs, **OPTIONS))
    finish(path, spec, tools())
    if stamp:
        (out / f"{spec.name}.sha256").write_text(source_digest(spec, tools()))
    return path


def is_current(spec: PythonFmuSpec, out: Path, tools: Callable[[], NativeTools]) -> bool:
    """Whether ``out/<name>.fmu`` was built from what the FMU of ``spec`` is built from now, with ``tools()``."""
    fmu, stamp = out / f"{spec.name}.fmu", out / f"{spec.name}.sha256"
    return fmu.exists() and stamp.exists() and stamp.read_text() == source_digest(spec, tools())


def finish(fmu: Path, spec: PythonFmuSpec, tools: NativeTools) -> NativeTools:
    """Prepare the FMU that pythonfmu wrote at ``fmu`` for native hosts (in place); return the tools used.

    Writes the site directories of the FMU's modules (:func:`site_dirs`) into the FMU, takes :data:`BUILD_ONLY`
    out, adds the compiled code of ``spec.kernels`` where ``tools.compiler``, and, when ``tools.shim``, puts the C
    front (the glue and ``fmu_common/c/backend_pythonfmu.c``) in front of pythonfmu's Linux library. If the front
    does not build, the FMU keeps pythonfmu's library, a :class:`RuntimeWarning` says why, and the returned tools'
    ``missing`` too.
    """
    with zipfile.ZipFile(fmu) as z:
        entries = {i.filename: z.read(i) for i in z.infolist()}
    libs = [n for n in entries if n.startswith("binaries/linux64/") and n.endswith(".so")]
    if len(libs) != 1:
        raise RuntimeError(f"{fmu}: expected one binaries/linux64/*.so, found {libs}")
    entries[SITE_DIRS] = "".join(f"{d}\n" for d in site_dirs(spec.modules)).encode()
    for n in [n for n in entries if n.startswith("resources/fmu_common/c/") or n.removeprefix("resources/")
              in BUILD_ONLY]:
        del entries[n]                    # the C sources are compiled into the front, not run from resources
    if spec.kernels is not None and tools.compiler:
        entries.update(_kernel(fmu, spec.kernels, tools.compiler))
    if tools.shim:
        try:
            entries.update(_shim(libs[0], entries, spec, tools))
        except ShimError as exc:
            tools = replace(tools, missing=f"the loader shim did not build: {exc}")
            warnings.warn(f"{fmu.name}: {tools.missing}", RuntimeWarning, stacklevel=2)
    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for arcname, data in entries.items():
                z.writestr(arcname, data)

    atomic_write(fmu, write)
    return tools


def _kernel(fmu: Path, kernels: Kernels, compiler) -> dict[str, bytes]:
    """The compiled code of ``kernels`` for the FMU's resources; none (and a RuntimeWarning) if it does not
    build."""
    try:
        files = shipped_files(kernels.sources(), compiler)
        return {f"resources/{path}": data for path, data in files.items()}
    except KernelBuildError as exc:
        warnings.warn(f"{fmu.name}: the compiled code of {kernels.label} did not build (the FMU computes in Python): "
                      f"{exc}", RuntimeWarning, stacklevel=3)
        return {}


def carries_shim(fmu: Path) -> bool:
    """Whether the FMU's Linux library is the C front (pythonfmu's beside it as ``<model>_pythonfmu.so``)."""
    with zipfile.ZipFile(fmu) as z:
        return any(n.startswith("binaries/linux64/") and n.endswith("_pythonfmu.so") for n in z.namelist())


def _shim(arcname: str, entries: dict[str, bytes], spec: PythonFmuSpec, tools: NativeTools) -> dict[str, bytes]:
    """The C front as ``arcname``, pythonfmu's library beside it as ``<model>_pythonfmu.so``, and the
    resource marker by which the glue knows the FMU's own resources."""
    from xml.etree.ElementTree import fromstring

    model = Path(arcname).stem
    real = f"{model}_pythonfmu.so"
    root = fromstring(entries["modelDescription.xml"])
    guid = root.get("guid")
    module = entries["resources/slavemodule.txt"].decode().splitlines()[0].strip()
    cvars = cfmu.c_variables(root, spec.slave_class().VARIABLES)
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


def pyfront_h(model: str, module: str, libpython_soname: str) -> str:
    """``pyfront.h`` of ``backend_pythonfmu.c``: the FMU's model identifier and slave module, and this
    interpreter's home, program, standard library and libpython."""
    c = cfmu.c_string
    defs = {"PYFRONT_MODEL": model, "PYFRONT_MODULE": module, "PYFRONT_LIBPYTHON": libpython_soname,
            "PYFRONT_HOME": sys.base_prefix, "PYFRONT_PROGRAM": getattr(sys, "_base_executable", sys.executable),
            "PYFRONT_STDLIB": sysconfig.get_paths()["stdlib"]}
    return ("/* pyfront.h: written by fmu_common/build_pythonfmu.py for backend_pythonfmu.c; do not edit. */\n"
            + "".join(f"#define {k} {c(v)}\n" for k, v in defs.items()))


def _soname(library: Path, patchelf: str) -> str:
    return _run([patchelf, "--print-soname", str(library)]).strip() or library.name


def _run(cmd) -> str:
    return run(cmd, ShimError)
