"""The arm's C FMUs (``build/fmus/c/<name>.fmu``; used by ``build_fmus.py`` and :func:`arm_app.build.ensure_built`):
:data:`C_FMUS` (each unit's declaration and ``model.c`` generator, by name), :data:`DESCRIBED` (the FMUs of the
arms described as data) and thin functions by FMU name (:func:`build`, :func:`ensure_built`, :func:`is_current`)
that make a :class:`fmu_common.build_cfmu.CFmuSpec` (:func:`c_spec`) and build it with :mod:`fmu_common.build_cfmu`.

Imports: :mod:`fmu_common` (no FMI adapter), the units' declarations and C models (by name), :mod:`fmu_plant.chain`.
"""
from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass, replace
from pathlib import Path

from fmu_common import build_cfmu
from fmu_common.build_cfmu import (  # noqa: F401  the generic C FMU build, for the users of this module
    FMI_HEADERS, MINGW, CBuildError, CFmuSpec, Flavour, Generated, build_fmu, fmi_headers, flavour_digest, mingw)
from fmu_common.model_description import UnitDeclaration
from fmu_common.toolchain import find_compiler  # noqa: F401  (build_fmus.py)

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
# the C FMI 2.0 FMUs (of a CFmuSpec: c_spec); their digest also covers this module (the tables)
FLAVOUR = replace(build_cfmu.FMI2, modules=(*build_cfmu.FMI2.modules, Path(__file__)))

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


def _generator(name: str):
    """The generator module of FMU ``name`` and its function that writes model.c given the C variables' indices."""
    _, generator = C_FMUS[name]
    # a described arm's FMU: the generator told the arm (or its task axes)
    arm = (DESCRIBED[name].argument(),) if name in DESCRIBED else ()
    module, _, function = generator.partition(":")        # "module" (its model_c) or "module:function"
    gen = importlib.import_module(module)
    model_c = getattr(gen, function or "model_c")
    return gen, lambda index: model_c(index, *arm)


def c_spec(name: str) -> CFmuSpec:
    """What the C FMUs of FMU ``name`` are built from: its declaration, its model.c generator and its C flags."""
    gen, model_c = _generator(name)
    return CFmuSpec(name, declaration(name), model_c, tuple(gen.CFLAGS))


def unit_model(name: str):
    """What every kind of C FMU of unit ``name`` is made of: ``(its declaration, its FMI 2.0 model description's
    root, its C variables, the generator module, model.c)``."""
    gen, _ = _generator(name)
    spec = c_spec(name)
    root, cvars, text = build_cfmu.unit_model(spec)
    return spec.declaration, root, cvars, gen, text


def generate(name: str) -> Generated:
    """Everything of C FMU ``name`` but its binaries (:func:`fmu_common.build_cfmu.generate`)."""
    return build_cfmu.generate(c_spec(name))


def flavour_is_current(flavour: Flavour, name: str, out: Path) -> bool:
    """Whether ``out/<name>.fmu`` was built from what the ``flavour`` FMU ``name`` is built from now."""
    return build_cfmu.is_current(flavour, c_spec(name), out)


def ensure_flavour(flavour: Flavour, out: Path, names=None) -> dict[str, Path]:
    """Build the ``flavour`` FMUs that are missing or out of date (default: every unit with a C model); return
    their paths (:func:`fmu_common.build_cfmu.ensure_built`)."""
    names = list(C_FMUS) if names is None else list(names)
    return build_cfmu.ensure_built(flavour, out, (c_spec(n) for n in names))


def source_digest(name: str, compiler, cross) -> str:
    """Hash of everything C FMU ``name`` is built from (the generated files, the building modules and the
    compilers)."""
    return flavour_digest(FLAVOUR, c_spec(name), compiler, cross)


def build(name: str, out: Path = OUT, compiler=None, cross: str | None | bool = True) -> Path:
    """Build C FMU ``name`` into ``out/<name>.fmu`` (always) and its source digest beside it
    (:func:`fmu_common.build_cfmu.build_fmu`: binaries for linux64 and, with ``cross``, win64)."""
    return build_fmu(FLAVOUR, c_spec(name), out, compiler, cross)


def is_current(name: str, out: Path = OUT) -> bool:
    return flavour_is_current(FLAVOUR, name, out)


def ensure_built(out: Path = OUT, names=None) -> dict[str, Path]:
    """Build the C FMUs that are missing or out of date (default: all of :data:`C_FMUS`); return their paths.
    An FMU that cannot be built (no C compiler, or it fails) is left out: a :class:`RuntimeWarning` says why."""
    return ensure_flavour(FLAVOUR, out, names)
