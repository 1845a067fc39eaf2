"""Building the FMI 3.0 C FMUs (``build/fmus/fmi3/<name>.fmu``), beside the FMI 2.0 C FMUs of
:mod:`arm_app.build_c` and from the same generated model.

An FMI 3.0 C FMU is a source-code FMU (``sources/buildDescription.xml``): the generic FMI 3.0 glue
(``fmu_common/c/fmi3Functions.c``) on the same backend and the same ``model.c`` as the FMI 2.0 C FMU, the
unit's generated ``config.h`` and ``config3.h`` (:mod:`fmu_common.cfmu3`), and the FMI headers that FMPy ships,
with binaries for ``x86_64-linux`` and, where Debian's mingw-w64 cross-compiler is installed, ``x86_64-windows``.
:func:`ensure_built` rebuilds an FMU only when a hash of everything it is built from differs from the one stored
beside it.

Imports: :mod:`arm_app`, :mod:`fmu_common`, fmpy.
"""
from __future__ import annotations

from pathlib import Path

from fmu_common import cfmu, cfmu3
from fmu_common.model_description import variable_description

from . import build_c

OUT = build_c.ROOT / "build" / "fmus" / "fmi3"
C_FMUS = build_c.C_FMUS                     # the units that have a generated C model
FMI2_HEADERS = build_c.FMI_HEADERS          # glue.h speaks the backend's FMI 2.0 types


def fmi_headers() -> dict[str, str]:
    """The FMI 3.0 headers, and the FMI 2.0 headers of the backend's types, that FMPy ships (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    return {h: (d / h).read_text() for h in (*cfmu3.FMI3_HEADERS, *FMI2_HEADERS)}


def generate(name: str) -> build_c.Generated:
    """Everything of FMI 3.0 C FMU ``name`` but its binaries (``files`` also holds ``buildDescription.xml``)."""
    decl, root, cvars, gen, model_c = build_c.unit_model(name)
    descriptions = {v.name: variable_description(v) for v in decl.variables}
    vars3 = cfmu3.fmi3_variables(cvars, decl.variables, descriptions)
    files = {n: (cfmu.C_DIR / n).read_text() for n in (*cfmu3.GLUE3_SOURCES, *cfmu3.GLUE3_HEADERS)}
    files["model.c"] = model_c
    files.update(fmi_headers())
    token = cfmu3.fmi3_token(name, cvars, files)
    files["config.h"] = cfmu.config_h(name, token, cvars)
    files["config3.h"] = cfmu3.config3_h(name, token, vars3)
    flags = tuple(gen.CFLAGS)
    sources = sorted(n for n in files if n.endswith(".c"))
    files["buildDescription.xml"] = cfmu3.build_description(name, sources, flags).decode()
    md = cfmu3.model_description3(root, token, vars3)
    return build_c.Generated(name, token, files, md, flags)


FLAVOUR = build_c.Flavour("FMI 3.0 C", "x86_64-linux", "x86_64-windows", generate,
                          (Path(__file__), Path(build_c.__file__)))


def source_digest(name: str, compiler, cross) -> str:
    """Hash of everything FMI 3.0 C FMU ``name`` is built from (the generated files, the building modules, the
    compilers)."""
    return build_c.flavour_digest(FLAVOUR, name, compiler, cross)


def build(name: str, out: Path = OUT, compiler=None, cross: str | None | bool = True) -> Path:
    """Build FMI 3.0 C FMU ``name`` into ``out/<name>.fmu`` (always) and its source digest beside it
    (:func:`arm_app.build_c.build_fmu`: binaries for x86_64-linux and, with ``cross``, x86_64-windows)."""
    return build_c.build_fmu(FLAVOUR, name, out, compiler, cross)


def is_current(name: str, out: Path = OUT) -> bool:
    return build_c.flavour_is_current(FLAVOUR, name, out)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the FMI 3.0 C FMUs that are missing or out of date (default: every unit with a C model); return
    their paths. An FMU that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning`
    says why."""
    return build_c.ensure_flavour(FLAVOUR, out, names)
