"""Shared fixtures: the FMUs are built once per session (only if missing or out of date)."""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pytest_collection_modifyitems(config, items):
    """Every test that needs the built FMUs carries the ``fmu`` marker."""
    for item in items:
        if "fmus" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.fmu)


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def fmus():
    from cosim.build import ensure_built

    return ensure_built()


def require(module: str):
    """Import ``module``; skip the test where it is missing, fail instead under CI=true."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if in_ci():
            pytest.fail(f"{module} is a test dependency and must be installed in CI: {exc}")
        pytest.skip(f"{module} is not installed", allow_module_level=True)
