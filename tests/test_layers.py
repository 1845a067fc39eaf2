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
