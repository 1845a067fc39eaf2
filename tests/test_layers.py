"""Nothing imports upwards: the shared unit machinery, the unit packages, the generic co-simulation library,
the arm's application and the study are layers, and no package's modules import each other in a circle.

Read from the source (every ``import`` and ``from ... import``, also inside functions),
so a lazy import cannot hide a dependency.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNITS = {"fmu_plant", "fmu_controller", "fmu_trajectory"}
PROJECT = {"fmu_common", *UNITS, "cosim", "arm_app", "study"}
# bottom up: fmu_common -> the units | cosim (beside them, importing neither) -> arm_app -> study -> the CLI
ALLOWED = {
    "fmu_common": set(),
    "fmu_trajectory": {"fmu_common"},
    "fmu_plant": {"fmu_common"},
    "fmu_controller": {"fmu_common", "fmu_plant"},
    "cosim": {"fmu_common"},
    "arm_app": {"fmu_common", *UNITS, "cosim"},
    "study": {"fmu_common", *UNITS, "cosim", "arm_app"},
}
COMMAND_LINE = ROOT / "cosim" / "__main__.py"   # the one module on top of every layer
ABOVE_BOTH = {COMMAND_LINE}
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
        if path in ABOVE_BOTH:
            continue
        bad = imported_packages(path) - ALLOWED[package] - {package}
        if bad:
            wrong[str(path.relative_to(ROOT))] = sorted(bad)
    assert wrong == {}


def test_the_command_line_is_the_one_module_above_both():
    assert {"study", "arm_app"} <= imported_packages(COMMAND_LINE)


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
    return [p for p in sorted((ROOT / "cosim").rglob("*.py")) if p != COMMAND_LINE]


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
# only the atomic files, the code generator those three
SHARED_MODULES = {"xp": set(), "toolchain": {"files"}, "files": set(), "codegen": {"files", "toolchain", "xp"},
                  "bounds": {"errors"}, "rules": {"errors", "xp"}}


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
