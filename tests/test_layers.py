"""Nothing imports upwards: the shared unit machinery, the unit packages, the generic co-simulation library (with
the command line's framework), the arm's application and the study are layers, no two packages import each other in
a circle, and no package's modules do.

Read from the source (every ``import`` and ``from ... import``, also inside functions),
so a lazy import cannot hide a dependency.
"""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNITS = {"fmu_plant", "fmu_controller", "fmu_trajectory"}
PROJECT = {"fmu_common", *UNITS, "cosim", "arm_app", "study"}
# bottom up: fmu_common -> the units | cosim (beside them, importing neither; with the command line's framework and
# its commands for any FMU, cosim/cli.py) -> arm_app (with its commands, arm_app/commands.py) -> study (with its
# commands, study/commands.py); every module of each package, cosim/__main__.py and cosim/cli.py included
ALLOWED = {
    "fmu_common": set(),
    "fmu_trajectory": {"fmu_common"},
    "fmu_plant": {"fmu_common"},
    "fmu_controller": {"fmu_common", "fmu_plant"},
    "cosim": {"fmu_common"},
    "arm_app": {"fmu_common", *UNITS, "cosim"},
    "study": {"fmu_common", *UNITS, "cosim", "arm_app"},
}
# what the generic library takes of the shared unit machinery: the generic parts only
COSIM_SHARED = {"fmu_common.files", "fmu_common.toolchain", "fmu_common.xp"}   # xp: the event rule is traced


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out & PROJECT


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_a_package_imports_only_the_layers_below_it(package):
    wrong = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        bad = imported_packages(path) - ALLOWED[package] - {package}
        if bad:
            wrong[str(path.relative_to(ROOT))] = sorted(bad)
    assert wrong == {}


def test_no_two_packages_import_each_other_in_a_circle():
    graph = {package: set().union(*(imported_packages(p) for p in (ROOT / package).rglob("*.py"))) - {package}
             for package in sorted(ALLOWED)}
    assert graph["arm_app"] >= {"cosim"} and graph["study"] >= {"arm_app"}     # the check reads real imports
    assert circles(graph) == set()


def test_the_command_line_of_any_fmu_loads_no_arm(tmp_path):
    """``python -m cosim info FMU`` (and importing the command line) imports no unit, no arm_app and no study,
    although those layers' commands are installed."""
    import third_party_units

    fmu = third_party_units.build("LowPass", tmp_path)
    probe = ("import runpy, sys\n"
             f"sys.argv = ['cosim', 'info', {str(fmu)!r}]\n"
             "try:\n"
             "    runpy.run_module('cosim', run_name='__main__', alter_sys=True)\n"
             "except SystemExit as exc:\n"
             "    print('exit', exc.code)\n"
             "print('loaded', sorted({m.split('.')[0] for m in sys.modules} & {'arm_app', 'study', 'fmu_plant', "
             "'fmu_controller', 'fmu_trajectory'}))\n")
    out = run_probe(probe)
    assert "LowPass" in out and "exit 0" in out, out
    # the arm's commands are installed all the same (a stale install lacks them: reinstall, pip install -e .)
    names = subprocess.run([sys.executable, "-c", "from importlib.metadata import entry_points as e; "
                            "print(sorted(p.name for p in e(group='cosim.commands')))"],
                           cwd=ROOT, capture_output=True, text=True, timeout=60).stdout
    assert "'run'" in names and "'demo'" in names, names


def imported_modules(path: Path) -> set[str]:
    """The absolute names of the modules ``path`` imports (relative imports resolved against its package)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
                out |= {module} if node.module else {f"{base}.{a.name}" for a in node.names}
            elif node.module:
                out.add(node.module)
    return out


def generic_library_files() -> list[Path]:
    return sorted((ROOT / "cosim").rglob("*.py"))


def test_the_generic_library_imports_no_arm_package():
    arm = UNITS | {"arm_app", "study"}
    wrong = {str(p.relative_to(ROOT)): sorted(imported_packages(p) & arm) for p in generic_library_files()}
    assert {k: v for k, v in wrong.items() if v} == {}


def test_the_generic_library_takes_only_the_generic_shared_modules():
    taken = {m.split(".", 2)[0] + "." + m.split(".")[1] for p in generic_library_files()
             for m in imported_modules(p) if m.startswith("fmu_common.")}
    assert taken <= COSIM_SHARED, sorted(taken - COSIM_SHARED)
    # and its code (docstrings and comments aside) names no arm FMU and no arm instance
    for path in generic_library_files():
        code = ast.unparse(without_docstrings(ast.parse(path.read_text())))
        for name in ("ArmPlant", "TaskSpaceController", "TaskTrajectory", "JointPidController", "p_ref", "tau["):
            assert name not in code, (path.name, name)


def without_docstrings(tree: ast.Module) -> ast.Module:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return tree


def module_graph(package: str) -> dict[str, set[str]]:
    """``{module: the modules of the same package it imports}`` (``package.__init__`` as ``package``)."""
    names = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return {name: {m for m in imported_modules(path) if m in names and m != name and m != package}
            for name, path in names.items()}


def circles(graph: dict[str, set[str]]) -> set[tuple[str, ...]]:
    """The modules of ``graph`` that import each other in a circle: its strongly connected components of more
    than one module (Tarjan), each a sorted tuple."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = set()

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                out.add(tuple(sorted(component)))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return out


def test_the_circle_check_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == {("a", "b", "c")}
    assert circles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == set()


# no package has a circle: its equations, their compiled versions and the core that loads them are separate
# modules, each importing only the ones before it; a new circle fails
@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_no_two_modules_of_a_package_import_each_other_in_a_circle(package):
    assert circles(module_graph(package)) == set()


# inside the shared layer: the array namespaces and the atomic files import nothing of the project, the toolchain
# only the atomic files, the code generator those three; the FMI adapter's pieces (the call guard, the state
# format, what pythonfmu 0.7 leaves out) import nothing of the project, the model description the declarations, the
# C glue's log categories and the state format, and the pythonfmu adapter composes them; the builds (the pythonfmu
# FMU with its C front, the C FMU of FMI 2.0 and 3.0) take the FMI writers, the toolchain and the atomic files
SHARED_MODULES = {"xp": set(), "toolchain": {"files"}, "files": set(), "codegen": {"files", "toolchain", "xp"},
                  "bounds": {"errors"}, "rules": {"errors", "xp"},
                  "call_guard": set(), "fmu_state": set(), "pythonfmu_gaps": set(), "cfmu": {"params"},
                  "model_description": {"cfmu", "fmu_state", "params"},
                  "slave": {"call_guard", "fmu_state", "model_description", "params", "pythonfmu_gaps"},
                  "errors": set(), "params": {"bounds"}, "cfmu3": {"cfmu", "params"}, "host_env": set(),
                  "build_pythonfmu": {"cfmu", "codegen", "files", "model_description", "toolchain"},
                  "build_cfmu": {"cfmu", "cfmu3", "files", "model_description", "toolchain"}}


def shared_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:     # from .x import y, from . import x
                out |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
            elif node.level == 0 and node.module == "fmu_common":     # from fmu_common import x
                out |= {a.name for a in node.names}
            elif node.level == 0 and node.module and node.module.startswith("fmu_common."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out |= {a.name.split(".")[1] for a in node.names if a.name.startswith("fmu_common.")}
    return out


def test_every_module_of_the_shared_layer_has_its_place_in_the_table():
    modules = {p.stem for p in (ROOT / "fmu_common").glob("*.py")} - {"__init__"}
    assert modules == set(SHARED_MODULES)
    # every form of import is read: a module that imports a sibling as "from fmu_common import x" is seen
    assert "cfmu" in shared_modules(ROOT / "fmu_common" / "cfmu3.py")
    assert circles({m: shared_modules(ROOT / "fmu_common" / f"{m}.py") & set(SHARED_MODULES)
                    for m in SHARED_MODULES}) == set()


@pytest.mark.parametrize("module", sorted(SHARED_MODULES))
def test_the_code_generator_and_the_array_namespaces_sit_at_the_bottom_of_the_shared_layer(module):
    assert shared_modules(ROOT / "fmu_common" / f"{module}.py") <= SHARED_MODULES[module]


def test_the_units_kernels_say_what_to_trace_and_define_no_generator():
    # the generic tracer, writers and loader are fmu_common.codegen's; a unit's kernel module holds functions only
    for path in (ROOT / "fmu_plant" / "kernel.py", ROOT / "fmu_controller" / "law_kernel.py",
                 ROOT / "fmu_controller" / "joint_kernel.py", ROOT / "fmu_trajectory" / "kernel.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        assert [n.name for n in ast.walk(tree) if isinstance(n, ast.ClassDef)] == [], path.name
        from_plant_kernel = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                             and n.module == "fmu_plant.kernel" for a in n.names}
        assert from_plant_kernel <= {"MODEL_PARAMS", "traced_model", "N_INERTIAL"}, path.name


def test_each_fmu_bundles_exactly_the_packages_its_slave_imports_transitively():
    import zipfile

    from arm_app import build

    for name, (script, packages) in build.FMUS.items():
        need, todo = set(), [Path(script).parts[0]]
        while todo:
            pkg = todo.pop()
            if pkg not in need:
                need.add(pkg)
                todo += sorted(set().union(*(imported_packages(p) for p in (ROOT / pkg).rglob("*.py"))) - {"cosim",
                                                                                                           "study"})
        assert set(packages) == need, name
        assert "arm_app" not in packages and "cosim" not in packages, name
    assert "fmu_plant" not in build.FMUS["TaskTrajectory"][1]
    fmu = build.ensure_built(names=["TaskTrajectory"])["TaskTrajectory"]
    shipped = {n.split("/")[1] for n in zipfile.ZipFile(fmu).namelist() if n.startswith("resources/fmu_")}
    assert shipped == {"fmu_common", "fmu_trajectory"}
    # the shared package ships without its build modules (never run in an FMU)
    names = set(zipfile.ZipFile(fmu).namelist())
    assert "resources/fmu_common/slave.py" in names
    assert not {n for n in names if n.startswith("resources/fmu_common/build_")}, sorted(names)


# what a unit declares (fmu_common.model_description, the units' *_unit modules) and the C FMI 2.0 and 3.0 builds
# written from it import no pythonfmu adapter: neither pythonfmu nor fmu_common.slave nor a unit's slave module
DECLARING = ("fmu_common/model_description.py", "fmu_common/cfmu.py", "fmu_common/cfmu3.py", "fmu_plant/plant_unit.py",
             "fmu_controller/controller_unit.py", "fmu_trajectory/trajectory_unit.py", "fmu_common/build_cfmu.py",
             "arm_app/build_c.py",
             "arm_app/build_fmi3.py", "fmu_plant/cmodel.py", "fmu_controller/cmodel.py", "fmu_trajectory/cmodel.py")


def adapter_modules(path: Path) -> set[str]:
    """The pythonfmu adapter's modules ``path`` imports (``from fmu_common import slave`` read as well)."""
    names = set(imported_modules(path))
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in PROJECT:
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in names if m.split(".")[0] == "pythonfmu" or m == "fmu_common.slave"
            or m.endswith("_slave") or m.endswith(".trajectory_fmi")}


@pytest.mark.parametrize("path", DECLARING)
def test_the_declarations_and_the_c_builds_import_no_pythonfmu_adapter(path):
    assert adapter_modules(ROOT / path) == set()


def test_the_adapter_check_sees_an_adapter_import():
    assert adapter_modules(ROOT / "fmu_plant" / "plant_slave.py") >= {"fmu_common.slave"}
    assert "pythonfmu" in adapter_modules(ROOT / "fmu_common" / "slave.py")


def test_the_c_builds_take_each_declaration_from_a_unit_module():
    from arm_app import build_c

    modules = {spec.partition(":")[0] for spec, _ in build_c.C_FMUS.values()}
    assert modules == {"fmu_plant.plant_unit", "fmu_controller.controller_unit", "fmu_trajectory.trajectory_unit"}


def run_probe(probe: str) -> str:
    """Run ``probe`` in a fresh interpreter; it must exit 0 and print, last, ``loaded []`` (no module it checks was
    imported). Returns its output."""
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "loaded []", out.stdout
    return out.stdout


def test_every_c_fmu_is_generated_without_pythonfmu():
    """Generating every C FMI 2.0 and 3.0 FMU loads neither pythonfmu nor the pythonfmu adapter (the unit's
    declaration and its C model are all it takes)."""
    probe = ("import sys\n"
             "from arm_app import build_c, build_fmi3\n"
             "for name in build_c.C_FMUS:\n"
             "    build_c.generate(name), build_fmi3.generate(name)\n"
             "print('loaded', sorted(m for m in sys.modules if m.split('.')[0] == 'pythonfmu'"
             " or m == 'fmu_common.slave' or m.endswith('_slave')))\n")
    run_probe(probe)
