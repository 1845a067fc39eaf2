"""Building the Python-free C FMUs (``build/fmus/c/<name>.fmu``; used by ``build_fmus.py`` and
:func:`arm_app.build.ensure_built`).

A C FMU is a source-code FMU (FMI 2.0 ``<SourceFiles>``): the generic glue (``fmu_common/c``), the unit's
generated ``config.h`` (:mod:`fmu_common.cfmu`) and ``model.c`` (e.g. :mod:`fmu_plant.cmodel`), and the FMI
headers that FMPy ships, with binaries for linux64 and, where Debian's mingw-w64 cross-compiler is installed,
win64. Its model description is written from the unit's declaration (:func:`declaration`, the one its pythonfmu
FMU declares; no pythonfmu class is imported) and has a GUID of its own. :func:`ensure_built` rebuilds an FMU
only when a hash of everything it is built from differs from the one stored beside it. :func:`build_fmu` builds
every kind of C FMU (a :class:`Flavour`): these and the FMI 3.0 ones of :mod:`arm_app.build_fmi3`.

Imports: :mod:`fmu_common` (no FMI adapter but :mod:`fmu_common.cfmu`), the units' declarations and C models (by
name), :mod:`fmu_plant.chain`, fmpy.
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import os
import shutil
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fmu_common import cfmu
from fmu_common.files import atomic_write
from fmu_common.model_description import CAPABILITIES, UnitDeclaration, fmi2_description
from fmu_common.toolchain import find_compiler, run

ROOT = Path(__file__).resolve().parents[1]
# the plants of the arms described as data: one FMU per description fmu_plant/arms/<arm>.toml, named <Arm>Plant,
# all from one slave template (its class and arm set per FMU: arm_app.build.script_text)
ARMS_DIR = ROOT / "fmu_plant" / "arms"
DESCRIBED_SCRIPT = "fmu_plant/described_plant_slave.py"
ARM_FMUS = {f"{p.stem.capitalize()}Plant": p.stem for p in sorted(ARMS_DIR.glob("*.toml"))}
# the same arms' task-space controllers, <Arm>Controller, from their template
DESCRIBED_CONTROLLER_SCRIPT = "fmu_controller/described_controller_slave.py"
ARM_CONTROLLER_FMUS = {f"{arm.capitalize()}Controller": arm for arm in ARM_FMUS.values()}
# and their trajectories, <Arm>Trajectory: the references along the arm's task axes
DESCRIBED_TRAJECTORY_SCRIPT = "fmu_trajectory/described_trajectory_slave.py"
ARM_TRAJECTORY_FMUS = {f"{arm.capitalize()}Trajectory": arm for arm in ARM_FMUS.values()}


@dataclass(frozen=True)
class Described:
    """One FMU of an arm described as data: the arm, its slave template (``script``, whose class ``template`` the
    build renames), the module and function that give its pythonfmu slave class of the arm (``factory``) and
    its declaration (``declaration``, given the same arguments), and what it is (``what``)."""

    arm: str
    script: str
    template: str
    factory: str
    declaration: str
    what: str
    axes: bool = False          # the factory takes the arm's task axes (the description's ``task``), not the arm

    def argument(self):
        """What :attr:`factory` and the C generator are called with: the arm's name, or its task axes."""
        if not self.axes:
            return self.arm
        from fmu_plant.chain import load_description

        return load_description(self.arm).task

    def start(self) -> tuple:
        """The start values the trajectory's :attr:`factory` is given after the axes, ``(name, value)`` pairs: the
        lift of the arm's scenario from the tip of its start pose (:func:`arm_app.scenarios.lift_start`); ``()``
        for the arm's other units."""
        if not self.axes:
            return ()
        from .scenarios import lift_start

        return tuple(sorted(lift_start(self.arm).items()))

    def factory_arguments(self) -> tuple:
        """What :attr:`factory` is called with: :meth:`argument`, then :meth:`start` where there is one."""
        start = self.start()
        return (self.argument(), start) if start else (self.argument(),)


DESCRIBED = {
    **{name: Described(arm, DESCRIBED_SCRIPT, "DescribedPlant", "fmu_plant.plant_slave:described_plant",
                       "fmu_plant.plant_unit:described_declaration", "the plant") for name, arm in ARM_FMUS.items()},
    **{name: Described(arm, DESCRIBED_CONTROLLER_SCRIPT, "DescribedController",
                       "fmu_controller.controller_slave:described_controller",
                       "fmu_controller.controller_unit:described_declaration", "the task-space controller")
       for name, arm in ARM_CONTROLLER_FMUS.items()},
    **{name: Described(arm, DESCRIBED_TRAJECTORY_SCRIPT, "DescribedTrajectory",
                       "fmu_trajectory.trajectory_fmi:task_trajectory",
                       "fmu_trajectory.trajectory_unit:trajectory_declaration", "the task-space reference", axes=True)
       for name, arm in ARM_TRAJECTORY_FMUS.items()},
}
"""Every FMU of the arms described as data (``fmu_plant/arms/<arm>.toml``): a described arm gives its plant and
its controller and its trajectory."""
OUT = ROOT / "build" / "fmus" / "c"
MINGW = "x86_64-w64-mingw32-gcc"
# FMU name -> (module:callable that gives its declaration, the module whose model_c() writes model.c, or
# module:function)
C_FMUS = {"ArmPlant": ("fmu_plant.plant_unit:ARM_PLANT.declaration", "fmu_plant.cmodel"),
          "TaskTrajectory": ("fmu_trajectory.trajectory_unit:trajectory_declaration", "fmu_trajectory.cmodel"),
          "TaskSpaceController": ("fmu_controller.controller_unit:ARM_CONTROLLER.declaration",
                                  "fmu_controller.cmodel:task_space_model_c"),
          "JointPidController": ("fmu_controller.controller_unit:joint_pid_declaration",
                                 "fmu_controller.cmodel:joint_model_c")}
# every FMU of the described arms (DESCRIBED): its unit's generator, given what the template's factory is given
# (the arm; the trajectory: the arm's task axes)
_DESCRIBED_C = {"fmu_plant.plant_unit:described_declaration": "fmu_plant.cmodel:described_model_c",
                "fmu_controller.controller_unit:described_declaration": "fmu_controller.cmodel:described_model_c",
                "fmu_trajectory.trajectory_unit:trajectory_declaration": "fmu_trajectory.cmodel:model_c"}
C_FMUS.update({name: (spec.declaration, _DESCRIBED_C[spec.declaration]) for name, spec in DESCRIBED.items()})
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# the capability flags of every kind of the arm's FMUs (pythonfmu's build options; the declarations carry the
# same, fmu_common.model_description.CAPABILITIES)
OPTIONS = dict(CAPABILITIES)
# only the fmi2 functions are exported; the glue's and the model's symbols stay hidden
LINK = ("-shared", "-fPIC", "-fvisibility=hidden")


class CBuildError(RuntimeError):
    """Generating or compiling a C FMU failed (the message names the command and its error)."""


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


def fmi_headers() -> dict[str, str]:
    """The FMI 2.0 headers FMPy ships (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    return {h: (d / h).read_text() for h in FMI_HEADERS}


@dataclass(frozen=True)
class Flavour:
    """One kind of C FMU that :func:`build_fmu` makes: its name in messages (``label``), the folders of its
    binaries under ``binaries/`` (``linux``, ``windows``), the function that generates it (``generate``) and the
    modules whose text its digest covers (``modules``)."""

    label: str
    linux: str
    windows: str
    generate: Callable[[str], Generated]
    modules: tuple


def resolve(spec: str):
    """The object ``module:name`` or ``module:name.attribute`` names (imported)."""
    module, _, path = spec.partition(":")
    return functools.reduce(getattr, path.split("."), importlib.import_module(module))


@functools.cache
def declaration(name: str) -> UnitDeclaration:
    """What the unit of FMU ``name`` declares (:data:`C_FMUS`; a described arm's given its arm, or its task axes and
    start values, as the template's factory is): the same declaration its pythonfmu FMU is written from."""
    spec = C_FMUS[name][0]
    return resolve(spec)(*(DESCRIBED[name].factory_arguments() if name in DESCRIBED else ()))


def unit_model(name: str):
    """What every kind of C FMU of unit ``name`` is made of: ``(its declaration, its FMI 2.0 model description's
    root, its C variables, the generator module, model.c)``."""
    _, generator = C_FMUS[name]
    decl = declaration(name)
    # a described arm's FMU: the generator told the arm (or its task axes)
    arm = (DESCRIBED[name].argument(),) if name in DESCRIBED else ()
    module, _, function = generator.partition(":")        # "module" (its model_c) or "module:function"
    gen = importlib.import_module(module)
    root = fmi2_description(decl, name, cfmu.GENERATION_TOOL)
    cvars = cfmu.c_variables(root, decl.variables)
    return decl, root, cvars, gen, getattr(gen, function or "model_c")({v.name: v.index for v in cvars}, *arm)


def generate(name: str) -> Generated:
    """Everything of C FMU ``name`` but its binaries."""
    _, root, cvars, gen, model_c = unit_model(name)
    files = {n: (cfmu.C_DIR / n).read_text() for n in (*cfmu.GLUE_SOURCES, *cfmu.GLUE_HEADERS)}
    files["model.c"] = model_c
    files.update(fmi_headers())
    guid = cfmu.c_guid(name, cvars, files)
    files["config.h"] = cfmu.config_h(name, guid, cvars)
    md = cfmu.model_description(root, guid, sorted(n for n in files if n.endswith(".c")))
    return Generated(name, guid, files, md, tuple(gen.CFLAGS))


def mingw() -> str | None:
    """The win64 cross-compiler (Debian's gcc-mingw-w64-x86-64), or None."""
    return shutil.which(MINGW)


def compile_binary(gen: Generated, src: Path, target: Path, compiler) -> Path:
    """Compile the sources in ``src`` into ``target`` with ``compiler`` (a command) and the FMU's flags."""
    sources = [src / n for n in gen.c_sources]
    extra = ("-static-libgcc",) if target.suffix == ".dll" else ()
    run([*compiler, *gen.flags, *LINK, *extra, "-Wall", f"-I{src}", "-o", target, *sources, "-lm"], CBuildError)
    return target


def flavour_digest(flavour: Flavour, name: str, compiler, cross) -> str:
    """Hash of everything the ``flavour`` FMU ``name`` is built from (the generated files, the modules that build
    it and the compilers)."""
    gen = flavour.generate(name)
    h = hashlib.sha256(gen.model_description)
    for n in sorted(gen.files):
        h.update(n.encode() + b"\0" + gen.files[n].encode())
    for module in flavour.modules:
        h.update(Path(module).read_bytes())
    for tool in (compiler[0] if compiler else None, cross):
        if tool:
            st = os.stat(tool)
            h.update(f"{tool}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()


def build_fmu(flavour: Flavour, name: str, out: Path, compiler=None, cross: str | None | bool = True) -> Path:
    """Build the ``flavour`` FMU ``name`` into ``out/<name>.fmu`` (always) and its source digest beside it: the
    generated sources, a binary for ``binaries/<flavour.linux>`` and, with a cross-compiler, one for
    ``binaries/<flavour.windows>``, and the resource marker.

    ``compiler``: the Linux compiler command (default :func:`fmu_common.toolchain.find_compiler`); ``cross``: the
    Windows cross-compiler (True: :func:`mingw`; None or False: none). Without a cross-compiler, or where it fails,
    the FMU has no Windows binary and a :class:`RuntimeWarning` says so; without a compiler, or where it fails,
    :class:`CBuildError`.
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise CBuildError("no C compiler found (set CC or install gcc)")
    cross = mingw() if cross is True else (cross or None)
    gen = flavour.generate(name)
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
    (out / f"{name}.sha256").write_text(flavour_digest(flavour, name, compiler, cross))
    return out / f"{name}.fmu"


def flavour_is_current(flavour: Flavour, name: str, out: Path) -> bool:
    """Whether ``out/<name>.fmu`` was built from what the ``flavour`` FMU ``name`` is built from now."""
    fmu, stamp = out / f"{name}.fmu", out / f"{name}.sha256"
    compiler = find_compiler()
    return (fmu.exists() and stamp.exists() and compiler is not None
            and stamp.read_text() == flavour_digest(flavour, name, compiler, mingw()))


def ensure_flavour(flavour: Flavour, out: Path, names=None) -> dict[str, Path]:
    """Build the ``flavour`` FMUs that are missing or out of date (default: every unit with a C model); return
    their paths. An FMU that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning`
    says why."""
    names = list(C_FMUS) if names is None else list(names)
    if find_compiler() is None:
        warnings.warn(f"no {flavour.label} FMUs built: no C compiler found (set CC or install gcc)", RuntimeWarning,
                      stacklevel=3)
        return {}
    built = {}
    for n in names:
        try:
            built[n] = (out / f"{n}.fmu") if flavour_is_current(flavour, n, out) else build_fmu(flavour, n, out)
        except CBuildError as exc:           # a compiler that fails: the FMU is left out, the rest goes on
            warnings.warn(f"no {flavour.label} FMU {n}: {exc}", RuntimeWarning, stacklevel=3)
    return built


FLAVOUR = Flavour("C", "linux64", "win64", generate, (Path(__file__),))


def source_digest(name: str, compiler, cross) -> str:
    """Hash of everything C FMU ``name`` is built from (the generated files, this module and the compilers)."""
    return flavour_digest(FLAVOUR, name, compiler, cross)


def build(name: str, out: Path = OUT, compiler=None, cross: str | None | bool = True) -> Path:
    """Build C FMU ``name`` into ``out/<name>.fmu`` (always) and its source digest beside it (:func:`build_fmu`:
    binaries for linux64 and, with ``cross``, win64)."""
    return build_fmu(FLAVOUR, name, out, compiler, cross)


def is_current(name: str, out: Path = OUT) -> bool:
    return flavour_is_current(FLAVOUR, name, out)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the C FMUs that are missing or out of date (default: all of :data:`C_FMUS`); return their paths.
    An FMU that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning` says why."""
    return ensure_flavour(FLAVOUR, out, names)
