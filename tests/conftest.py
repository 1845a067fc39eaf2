"""Shared fixtures: the FMUs are built once per session (only if missing or out of date)."""
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


# The modules that start Dask LocalClusters run first. Late in a full session (after every other
# module has loaded and freed FMUs in this process) LocalCluster's IO-loop thread did not start within
# distributed's 10 s (an AssertionError in distributed.utils.LoopRunner), reproducibly in the whole
# suite and never when these modules ran after any half of it; the cause is not found yet.
DASK_FIRST = ("test_sweep.py", "test_compare.py", "test_examples.py")


def pytest_collection_modifyitems(config, items):
    """Every test that needs the built FMUs carries the ``fmu`` marker; the Dask modules run first."""
    for item in items:
        if "fmus" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.fmu)
    items.sort(key=lambda item: item.path.name not in DASK_FIRST)   # stable: the order within stays


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="session")
def fmus():
    from arm_app.build import ensure_built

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


def runner_results(stdout: str) -> tuple[dict, list]:
    """The ``RESULT <json>`` lines of a case runner's output by case, and the cases it ``START``ed, in order
    (the protocol of ``tests/c_glue_runner.py``, ``fmi3_glue_runner.py`` and ``fmi3_fault_runner.py``)."""
    import json

    results, started = {}, []
    for line in stdout.splitlines():
        if line.startswith("RESULT "):
            r = json.loads(line[7:])
            results[r["case"]] = r
        elif line.startswith("START "):
            started.append(line[6:])
    return results, started
