"""The arm's FMI 3.0 C FMUs (``build/fmus/fmi3/<name>.fmu``), beside its FMI 2.0 C FMUs of :mod:`arm_app.build_c`
and from the same units (:data:`C_FMUS`): thin functions by FMU name that build the
:class:`fmu_common.build_cfmu.CFmuSpec` of :func:`arm_app.build_c.c_spec` as :data:`fmu_common.build_cfmu.FMI3`.

Imports: :mod:`arm_app.build_c`, :mod:`fmu_common`.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from fmu_common import build_cfmu

from . import build_c

OUT = build_c.ROOT / "build" / "fmus" / "fmi3"
C_FMUS = build_c.C_FMUS                     # the units that have a generated C model
FMI2_HEADERS = build_c.FMI_HEADERS          # glue.h speaks the backend's FMI 2.0 types
# the FMI 3.0 C FMUs (of a CFmuSpec); their digest also covers the arm's tables
FLAVOUR = replace(build_cfmu.FMI3, modules=(*build_cfmu.FMI3.modules, Path(__file__), Path(build_c.__file__)))
fmi_headers = build_cfmu.fmi3_headers


def generate(name: str) -> build_c.Generated:
    """Everything of FMI 3.0 C FMU ``name`` but its binaries (``files`` also holds ``buildDescription.xml``)."""
    return build_cfmu.generate3(build_c.c_spec(name))


def source_digest(name: str, compiler, cross) -> str:
    """Hash of everything FMI 3.0 C FMU ``name`` is built from (the generated files, the building modules, the
    compilers)."""
    return build_cfmu.flavour_digest(FLAVOUR, build_c.c_spec(name), compiler, cross)


def build(name: str, out: Path = OUT, compiler=None, cross: str | None | bool = True) -> Path:
    """Build FMI 3.0 C FMU ``name`` into ``out/<name>.fmu`` (always) and its source digest beside it
    (:func:`fmu_common.build_cfmu.build_fmu`: binaries for x86_64-linux and, with ``cross``, x86_64-windows)."""
    return build_cfmu.build_fmu(FLAVOUR, build_c.c_spec(name), out, compiler, cross)


def is_current(name: str, out: Path = OUT) -> bool:
    return build_c.flavour_is_current(FLAVOUR, name, out)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the FMI 3.0 C FMUs that are missing or out of date (default: every unit with a C model); return
    their paths. An FMU that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning`
    says why."""
    return build_c.ensure_flavour(FLAVOUR, out, names)
