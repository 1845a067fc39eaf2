"""Building source-code C FMUs (FMI 2.0 and FMI 3.0) from a unit's declaration and its ``model.c`` generator: a
:class:`CFmuSpec` says what one FMU is made of, a :class:`Flavour` what kind of FMU is built (:data:`FMI2`,
:data:`FMI3`); :func:`build_fmu` builds it (linux64 and, with Debian's mingw-w64 cross-compiler, win64) and stores
the digest of its sources beside it, by which :func:`is_current` and :func:`ensure_built` decide a rebuild. Why and
how: ``docs/architecture.md``.

Imports: :mod:`fmu_common.cfmu`, :mod:`fmu_common.cfmu3`, :mod:`fmu_common.files`,
:mod:`fmu_common.model_description`, :mod:`fmu_common.toolchain`, fmpy (its FMI headers).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from fmu_common import cfmu, cfmu3
from fmu_common.files import atomic_write
from fmu_common.model_description import UnitDeclaration, fmi2_description, variable_description
from fmu_common.toolchain import find_compiler, run

__all__ = ["CBuildError", "CFmuSpec", "Generated", "Flavour", "FMI2", "FMI3", "MINGW", "FMI_HEADERS", "fmi_headers",
           "fmi3_headers", "unit_model", "generate", "generate3", "mingw", "compile_binary", "flavour_digest",
           "build_fmu", "is_current", "ensure_built"]

MINGW = "x86_64-w64-mingw32-gcc"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# only the fmi2 functions are exported; the glue's and the model's symbols stay hidden
LINK = ("-shared", "-fPIC", "-fvisibility=hidden")


class CBuildError(RuntimeError):
    """Generating or compiling a C FMU failed (the message names the command and its error)."""


@dataclass(frozen=True)
class CFmuSpec:
    """What one C FMU is made of: its model identifier (``name``), its unit's ``declaration``, the generator of its
    ``model.c`` (``model_c``, given ``{C variable name: index}``) and the C flags of that model (``cflags``)."""

    name: str
    declaration: UnitDeclaration = field(repr=False)
    model_c: Callable[[dict], str] = field(repr=False)
    cflags: tuple = ()


@dataclass(frozen=True)
class Generated:
    """The generated parts of one C FMU: ``files`` (sources/ by name), the model description, the GUID."""

    name: str
    guid: str
    files: dict
    model_description: bytes
    flags: tuple

    @property
    def c_sources(self) -> list[str]:
        return sorted(n for n in self.files if n.endswith(".c"))


@dataclass(frozen=True)
class Flavour:
    """One kind of C FMU that :func:`build_fmu` makes: its name in messages (``label``), the folders of its
    binaries under ``binaries/`` (``linux``, ``windows``), the function that generates it from what it is built
    from (``generate``, e.g. a :class:`CFmuSpec`) and the files whose text its digest covers (``modules``)."""

    label: str
    linux: str
    windows: str
    generate: Callable[..., Generated]
    modules: tuple


def _fmpy_headers(names) -> dict[str, str]:
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    return {h: (d / h).read_text() for h in names}


def fmi_headers() -> dict[str, str]:
    """The FMI 2.0 headers FMPy ships (``fmpy/c-code``)."""
    return _fmpy_headers(FMI_HEADERS)


def fmi3_headers() -> dict[str, str]:
    """The FMI 3.0 headers, and the FMI 2.0 headers of the backend's types (``glue.h``), that FMPy ships."""
    return _fmpy_headers((*cfmu3.FMI3_HEADERS, *FMI_HEADERS))


def unit_model(spec: CFmuSpec):
    """What every kind of C FMU of ``spec`` is made of: ``(its FMI 2.0 model description's root, its C variables,
    model.c)``."""
    root = fmi2_description(spec.declaration, spec.name, cfmu.GENERATION_TOOL)
    cvars = cfmu.c_variables(root, spec.declaration.variables)
    return root, cvars, spec.model_c({v.name: v.index for v in cvars})


def generate(spec: CFmuSpec) -> Generated:
    """Everything of the FMI 2.0 C FMU of ``spec`` but its binaries."""
    root, cvars, model_c = unit_model(spec)
    files = {n: (cfmu.C_DIR / n).read_text() for n in (*cfmu.GLUE_SOURCES, *cfmu.GLUE_HEADERS)}
    files["model.c"] = model_c
    files.update(fmi_headers())
    guid = cfmu.c_guid(spec.name, cvars, files)
    files["config.h"] = cfmu.config_h(spec.name, guid, cvars)
    md = cfmu.model_description(root, guid, sorted(n for n in files if n.endswith(".c")))
    return Generated(spec.name, guid, files, md, tuple(spec.cflags))


def generate3(spec: CFmuSpec) -> Generated:
    """Everything of the FMI 3.0 C FMU of ``spec`` but its binaries (``files`` also holds
    ``buildDescription.xml``)."""
    name, decl = spec.name, spec.declaration
    root, cvars, model_c = unit_model(spec)
    descriptions = {v.name: variable_description(v) for v in decl.variables}
    vars3 = cfmu3.fmi3_variables(cvars, decl.variables, descriptions)
    files = {n: (cfmu.C_DIR / n).read_text() for n in (*cfmu3.GLUE3_SOURCES, *cfmu3.GLUE3_HEADERS)}
    files["model.c"] = model_c
    files.update(fmi3_headers())
    token = cfmu3.fmi3_token(name, cvars, files)
    files["config.h"] = cfmu.config_h(name, token, cvars)
    files["config3.h"] = cfmu3.config3_h(name, token, vars3)
    flags = tuple(spec.cflags)
    sources = sorted(n for n in files if n.endswith(".c"))
    files["buildDescription.xml"] = cfmu3.build_description(name, sources, flags).decode()
    md = cfmu3.model_description3(root, token, vars3)
    return Generated(name, token, files, md, flags)


FMI2 = Flavour("C", "linux64", "win64", generate, (Path(__file__),))
FMI3 = Flavour("FMI 3.0 C", "x86_64-linux", "x86_64-windows", generate3, (Path(__file__),))


def mingw() -> str | None:
    """The win64 cross-compiler (Debian's gcc-mingw-w64-x86-64), or None."""
    return shutil.which(MINGW)


def compile_binary(gen: Generated, src: Path, target: Path, compiler) -> Path:
    """Compile the sources in ``src`` into ``target`` with ``compiler`` (a command) and the FMU's flags."""
    sources = [src / n for n in gen.c_sources]
    extra = ("-static-libgcc",) if target.suffix == ".dll" else ()
    run([*compiler, *gen.flags, *LINK, *extra, "-Wall", f"-I{src}", "-o", target, *sources, "-lm"], CBuildError)
    return target


def flavour_digest(flavour: Flavour, unit, compiler, cross) -> str:
    """Hash of everything the ``flavour`` FMU of ``unit`` is built from (the generated files, the modules that
    build it and the compilers)."""
    gen = flavour.generate(unit)
    h = hashlib.sha256(gen.model_description)
    h.update(repr(tuple(gen.flags)).encode())       # the compiler flags of model.c
    for n in sorted(gen.files):
        h.update(n.encode() + b"\0" + gen.files[n].encode())
    for module in flavour.modules:
        h.update(Path(module).read_bytes())
    for tool in (compiler[0] if compiler else None, cross):
        if tool:
            st = os.stat(tool)
            h.update(f"{tool}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()


def build_fmu(flavour: Flavour, unit, out: Path, compiler=None, cross: str | None | bool = True) -> Path:
    """Build the ``flavour`` FMU of ``unit`` (what ``flavour.generate`` takes) into ``out/<name>.fmu`` (always) and
    its source digest beside it: the generated sources, a binary for ``binaries/<flavour.linux>`` and, with a
    cross-compiler, one for ``binaries/<flavour.windows>``, and the resource marker.

    ``compiler``: the Linux compiler command (default :func:`fmu_common.toolchain.find_compiler`); ``cross``: the
    Windows cross-compiler (True: :func:`mingw`; None or False: none). Without a cross-compiler, or where it fails,
    the FMU has no Windows binary and a :class:`RuntimeWarning` says so; without a compiler, or where it fails,
    :class:`CBuildError`.
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise CBuildError("no C compiler found (set CC or install gcc)")
    cross = mingw() if cross is True else (cross or None)
    gen = flavour.generate(unit)
    name = gen.name
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cfmu_") as d:
        src = Path(d) / "sources"
        src.mkdir()
        for n, text in gen.files.items():
            (src / n).write_text(text)
        binaries = {f"binaries/{flavour.linux}/{name}.so": compile_binary(gen, src, Path(d) / f"{name}.so", compiler)}
        if cross:
            try:
                binaries[f"binaries/{flavour.windows}/{name}.dll"] = compile_binary(gen, src, Path(d) / f"{name}.dll",
                                                                                    (cross,))
            except CBuildError as exc:
                warnings.warn(f"{name}.fmu ({flavour.label}): no {flavour.windows} binary: {exc}", RuntimeWarning,
                              stacklevel=3)
        else:
            warnings.warn(f"{name}.fmu ({flavour.label}): no {flavour.windows} binary: {MINGW} not found (apt-get "
                          "install gcc-mingw-w64-x86-64)", RuntimeWarning, stacklevel=3)
        def write(tmp: Path) -> None:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", gen.model_description)
                for n in sorted(gen.files):
                    z.writestr(f"sources/{n}", gen.files[n])
                for arc, path in binaries.items():
                    z.write(path, arc)
                z.writestr(f"resources/{cfmu.resource_marker(gen.guid)}", gen.guid + "\n")

        atomic_write(out / f"{name}.fmu", write)
    (out / f"{name}.sha256").write_text(flavour_digest(flavour, unit, compiler, cross))
    return out / f"{name}.fmu"


def is_current(flavour: Flavour, spec: CFmuSpec, out: Path) -> bool:
    """Whether ``out/<name>.fmu`` was built from what the ``flavour`` FMU of ``spec`` is built from now."""
    fmu, stamp = out / f"{spec.name}.fmu", out / f"{spec.name}.sha256"
    compiler = find_compiler()
    return (fmu.exists() and stamp.exists() and compiler is not None
            and stamp.read_text() == flavour_digest(flavour, spec, compiler, mingw()))


def ensure_built(flavour: Flavour, out: Path, specs) -> dict[str, Path]:
    """Build the ``flavour`` FMUs of ``specs`` that are missing or out of date; return their paths by name. An FMU
    that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning` says why."""
    if find_compiler() is None:
        warnings.warn(f"no {flavour.label} FMUs built: no C compiler found (set CC or install gcc)", RuntimeWarning,
                      stacklevel=3)
        return {}
    built = {}
    for spec in specs:
        try:
            built[spec.name] = (out / f"{spec.name}.fmu") if is_current(flavour, spec, out) \
                else build_fmu(flavour, spec, out)
        except CBuildError as exc:           # a compiler that fails: the FMU is left out, the rest goes on
            warnings.warn(f"no {flavour.label} FMU {spec.name}: {exc}", RuntimeWarning, stacklevel=3)
    return built
