"""Nothing imports upwards: the unit packages, the co-simulation library and the study are layers.

Read from the source (every ``import`` and ``from ... import``, also inside functions),
so a lazy import cannot hide a dependency.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = {"fmu_common", "fmu_plant", "fmu_controller", "fmu_trajectory", "cosim", "study"}
ALLOWED = {
    "fmu_common": set(),
    "fmu_trajectory": {"fmu_common"},
    "fmu_plant": {"fmu_common"},
    "fmu_controller": {"fmu_common", "fmu_plant"},
    "cosim": {"fmu_common", "fmu_plant", "fmu_controller", "fmu_trajectory"},
    "study": {"fmu_common", "fmu_plant", "fmu_controller", "fmu_trajectory", "cosim"},
}
ABOVE_BOTH = {ROOT / "cosim" / "__main__.py"}   # the command line, a thin layer over cosim and study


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
        if path in ABOVE_BOTH:
            continue
        bad = imported_packages(path) - ALLOWED[package] - {package}
        if bad:
            wrong[str(path.relative_to(ROOT))] = sorted(bad)
    assert wrong == {}


def test_the_command_line_is_the_one_module_above_both():
    assert "study" in imported_packages(ROOT / "cosim" / "__main__.py")


# inside the shared layer: the array namespaces and the toolchain import nothing of the project, the code
# generator only those two
SHARED_MODULES = {"xp": set(), "toolchain": set(), "files": set(), "codegen": {"toolchain", "xp"}, "bounds": {"errors"},
                  "rules": {"errors", "xp"}}


def shared_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                out.add(node.module.split(".")[0])
            elif node.level == 0 and node.module and node.module.startswith("fmu_common."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out |= {a.name.split(".")[1] for a in node.names if a.name.startswith("fmu_common.")}
    return out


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

    from cosim import build

    for name, (script, packages) in build.FMUS.items():
        need, todo = set(), [Path(script).parts[0]]
        while todo:
            pkg = todo.pop()
            if pkg not in need:
                need.add(pkg)
                todo += sorted(set().union(*(imported_packages(p) for p in (ROOT / pkg).rglob("*.py"))) - {"cosim",
                                                                                                           "study"})
        assert set(packages) == need, name
    assert "fmu_plant" not in build.FMUS["TaskTrajectory"][1]
    fmu = build.ensure_built(names=["TaskTrajectory"])["TaskTrajectory"]
    shipped = {n.split("/")[1] for n in zipfile.ZipFile(fmu).namelist() if n.startswith("resources/fmu_")}
    assert shipped == {"fmu_common", "fmu_trajectory"}
