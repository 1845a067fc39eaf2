"""The arm's pythonfmu FMUs (used by ``build_fmus.py``, the tests and the CLI): :data:`FMUS` (each with the project
packages its slave imports, read from the imports), :data:`OPTIONAL`, :data:`KERNEL_FMUS`, and thin functions by
FMU name (:func:`build`, :func:`ensure_built`, :func:`is_current`, :func:`finish`, :func:`build_variant`) that
make a :class:`fmu_common.build_pythonfmu.PythonFmuSpec` (:func:`spec`) and build it with
:mod:`fmu_common.build_pythonfmu` (the pythonfmu build, its C front, the digest). Why and how: ``docs/export.md``.

Imports: :mod:`fmu_common`, :mod:`cosim.native`, :mod:`arm_app.build_c`, :mod:`arm_app.build_fmi3`, the units (by
name), fmpy.
"""
from __future__ import annotations

import functools
import importlib
from pathlib import Path

from fmu_common import build_pythonfmu
from fmu_common.build_pythonfmu import (  # noqa: F401  the generic pythonfmu build, for the users of this module
    FRONT_HEADERS, FRONT_SOURCES, SITE_DIRS, Kernels, NativeTools, PythonFmuSpec, ShimError, carries_shim,
    fmi_include, pyfront_h, python_include)

from cosim.native import NativeHostUnavailable, libpython

from . import build_c, build_fmi3
from .build_c import ARM_FMUS, ARMS_DIR, DESCRIBED  # noqa: F401  ARMS_DIR: the descriptions, for users of build

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "fmus"

PROJECT_PACKAGES = ("fmu_common", "fmu_plant", "fmu_controller", "fmu_trajectory")   # what an FMU may bundle


def imported_packages(package: str) -> set[str]:
    """The project packages (:data:`PROJECT_PACKAGES`) that ``package``'s modules import, read from their source
    (every ``import`` and ``from ... import``, also inside functions)."""
    return build_pythonfmu.imported_packages(package, ROOT, PROJECT_PACKAGES)


def bundled_packages(script: str) -> tuple[str, ...]:
    """The project packages an FMU whose slave is ``script`` bundles: the script's package and every project
    package it imports, transitively (none by hand, none it does not need)."""
    return build_pythonfmu.bundled_packages(script, ROOT, PROJECT_PACKAGES)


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
# FMUs that carry compiled code, and the module whose KERNELS they ship (fmu_common.codegen.shipped_files)
KERNEL_FMUS = {"ArmPlant": "fmu_plant.kernel", "TaskSpaceController": "fmu_controller.law_kernel"}


def available() -> list[str]:
    """The FMUs this machine can build and run: the core ones, the described arms' FMUs, and the optional ones
    whose module imports."""
    import importlib.util

    names = [*CORE, *DESCRIBED]
    for name, (_, module) in OPTIONAL.items():
        if importlib.util.find_spec(module) is not None:
            names.append(name)
    return names


def _sources(packages) -> list[Path]:
    """What the packages ship: their Python modules and their data (the arm descriptions, ``*.toml``)."""
    return build_pythonfmu.shipped_sources([ROOT / p for p in packages], ROOT)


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


def kernels(name: str) -> Kernels | None:
    """The compiled code FMU ``name`` ships (:data:`KERNEL_FMUS`; a described chain's: the plant's dynamics or the
    controller's law of its number of joints), or None."""
    if name in KERNEL_FMUS:
        module = KERNEL_FMUS[name]
        return Kernels(module, lambda: importlib.import_module(module).KERNELS)
    if name in DESCRIBED and not DESCRIBED[name].axes:
        module = "fmu_plant.chain_kernel" if name in ARM_FMUS else "fmu_controller.law_kernel"
        return Kernels(module, lambda: _described_kernels(name))
    return None


def _described_kernels(name: str) -> tuple:
    """The kernels a described arm's FMU ``name`` ships for its chain's number of joints: the plant's dynamics, or
    the controller's law (both ``feedforward`` values)."""
    from fmu_plant.chain import load_description

    n = load_description(DESCRIBED[name].arm).n
    if name in ARM_FMUS:
        from fmu_plant.chain_kernel import kernels

        return kernels(n)
    from fmu_controller.law_kernel import law_source

    return tuple(functools.partial(law_source, ff, n) for ff in (False, True))


def spec(name: str) -> PythonFmuSpec:
    """What FMU ``name`` is built from (:data:`FMUS`, :data:`OPTIONAL`, :data:`KERNEL_FMUS`, :data:`DESCRIBED`)."""
    script, packages = FMUS[name]
    described = name in DESCRIBED         # the template written for this arm, under a file name of its own
    return PythonFmuSpec(name, ROOT / script, ROOT, tuple(ROOT / p for p in packages),
                         functools.partial(slave_class, name), text=script_text(name) if described else None,
                         filename=f"{name.lower()}_slave.py" if described else "", modules=modules(name),
                         kernels=kernels(name), builders=(Path(__file__), Path(build_c.__file__)))


def source_digest(name: str) -> str:
    """Hash of everything an FMU is built from (its slave, packages, the building modules, this one and
    :mod:`.build_c`, which holds the tables of the described arms)."""
    return build_pythonfmu.source_digest(spec(name), native_tools())


def native_tools() -> NativeTools:
    """What the C front needs on this machine (:func:`fmu_common.build_pythonfmu.native_tools`, with this
    interpreter's libpython, :func:`cosim.native.libpython`)."""
    try:
        lib, missing = libpython(), ""
    except NativeHostUnavailable as exc:
        lib, missing = None, str(exc)
    return build_pythonfmu.native_tools(lib, missing)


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
    return build_pythonfmu.site_dirs(modules(name))


def fmu_site_dirs() -> dict[str, list[str]]:
    """Each FMU this machine builds (:func:`available`) and the directories its third-party packages live in."""
    return {name: site_dirs(name) for name in available()}


def finish(fmu: Path, name: str, tools: NativeTools | None = None) -> NativeTools:
    """Prepare the FMU that pythonfmu wrote at ``fmu`` for native hosts, in place
    (:func:`fmu_common.build_pythonfmu.finish` of :func:`spec`); return the tools used."""
    return build_pythonfmu.finish(fmu, spec(name), native_tools() if tools is None else tools)


def slave_class(name: str):
    """The slave class of FMU ``name`` (imported from its script's module)."""
    if name in DESCRIBED:                 # the template's class for this arm
        return arm_slave_class(name)
    script = FMUS[name][0]
    return getattr(importlib.import_module(script.removesuffix(".py").replace("/", ".")), name)


@functools.cache
def arm_slave_class(name: str):
    """The slave class of the described arm's FMU ``name`` (:data:`DESCRIBED`: the template's, for its arm)."""
    spec = DESCRIBED[name]
    module, _, function = spec.factory.partition(":")
    factory = getattr(importlib.import_module(module), function)
    return type(name, (factory(*spec.factory_arguments()),), {"__module__": module})


def build(name: str, out: Path = OUT) -> Path:
    """Build one FMU (always) and write its source digest beside it."""
    return build_pythonfmu.build(spec(name), out, native_tools)


def is_current(name: str, out: Path = OUT) -> bool:
    return build_pythonfmu.is_current(spec(name), out, native_tools)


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
    """Build FMU ``name`` again under another model identifier (a second FMU of the same interface; no digest).

    The variant's slave script is the original with the class renamed, under a
    distinct file name (pythonfmu issue #228).
    """
    import re
    from dataclasses import replace

    if not re.fullmatch(r"[A-Za-z_]\w*", identifier):
        raise ValueError(f"model identifier must be a Python identifier, got {identifier!r}")
    script = FMUS[name][0]
    original = script_text(name)
    head = f"class {name}(Fmi2Slave):"
    if original.count(head) != 1:
        raise ValueError(f"{script} does not define {head!r} once")
    # a full copy of the slave script with the class renamed: a script that only
    # subclassed the imported class crashed pythonfmu 0.7 when the FMU was
    # instantiated a second time in one process (its module was freed in sys.modules)
    variant = replace(spec(name), text=original.replace(head, f"class {identifier}(Fmi2Slave):"),
                      filename=f"{identifier.lower()}_variant_slave.py")
    return build_pythonfmu.build(variant, Path(out), native_tools, stamp=False)
