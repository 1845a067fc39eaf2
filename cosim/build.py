"""Building the project's FMUs with pythonfmu (used by ``build_fmus.py``, the tests and the CLI).

Each FMU bundles the pure-Python packages its slave imports. The model
description is completed by the slave classes' ``to_xml`` (units,
dependencies, InitialUnknowns, DefaultExperiment). :func:`ensure_built`
rebuilds an FMU only when a hash of its sources differs from the one stored
beside it.
"""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "fmus"

# FMU name -> (slave script, project packages it bundles)
FMUS = {
    "ArmPlant": ("fmu_plant/arm_plant_slave.py", ("fmu_plant", "fmu_common")),
    "TaskSpaceController": ("fmu_controller/task_space_controller_slave.py",
                            ("fmu_controller", "fmu_plant", "fmu_common")),
    "TaskTrajectory": ("fmu_trajectory/task_trajectory_slave.py", ("fmu_trajectory", "fmu_plant", "fmu_common")),
    "JointPidController": ("fmu_controller/joint_pid_controller_slave.py",
                           ("fmu_controller", "fmu_plant", "fmu_common")),
}
# FMUs built only where their host needs are met (module that must be importable)
OPTIONAL = {
    "PinocchioArmPlant": (("fmu_plant/pinocchio_plant_slave.py", ("fmu_plant", "fmu_common")), "pinocchio"),
}
FMUS.update({name: spec for name, (spec, _) in OPTIONAL.items()})
CORE = ("ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController")


def available() -> list[str]:
    """The FMUs this machine can build and run: the core three, and the optional ones whose module imports."""
    import importlib.util

    names = list(CORE)
    for name, (_, module) in OPTIONAL.items():
        if importlib.util.find_spec(module) is not None:
            names.append(name)
    return names
OPTIONS = dict(needsExecutionTool="true", canHandleVariableCommunicationStepSize="true",
               canGetAndSetFMUstate="true", canSerializeFMUstate="true")


def _sources(packages) -> list[Path]:
    files = []
    for pkg in packages:
        files += sorted(p for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts)
    return files


def source_digest(name: str) -> str:
    """Hash of everything an FMU is built from (its slave, packages and this script)."""
    script, packages = FMUS[name]
    h = hashlib.sha256()
    for f in [ROOT / script, Path(__file__).resolve(), *_sources(packages)]:
        h.update(str(f.relative_to(ROOT)).encode())
        h.update(f.read_bytes())
    import pythonfmu
    h.update(pythonfmu.__version__.encode())
    return h.hexdigest()


def build(name: str, out: Path = OUT) -> Path:
    """Build one FMU (always) and write its source digest beside it."""
    from pythonfmu.builder import FmuBuilder

    script, packages = FMUS[name]
    out.mkdir(parents=True, exist_ok=True)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    path = FmuBuilder.build_FMU(ROOT / script, dest=out, project_files=[ROOT / p for p in packages], **OPTIONS)
    (out / f"{name}.sha256").write_text(source_digest(name))
    return Path(path)


def is_current(name: str, out: Path = OUT) -> bool:
    fmu, stamp = out / f"{name}.fmu", out / f"{name}.sha256"
    return fmu.exists() and stamp.exists() and stamp.read_text() == source_digest(name)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the FMUs that are missing or out of date (default: all :func:`available`); return their paths."""
    names = available() if names is None else list(names)
    return {n: (out / f"{n}.fmu") if is_current(n, out) else build(n, out) for n in names}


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
    original = (ROOT / script).read_text()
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
        return Path(FmuBuilder.build_FMU(src, dest=out, project_files=pkgs, **OPTIONS))
