"""What a sweep runs on a Dask worker: the backends, and the FMU files sent to the workers.

A backend is one function, ``(spec, cases, bundle) -> list[CaseResult]``, that
runs a chunk of cases on one worker; the client decides how many cases a task
holds (:attr:`Backend.cases_per_task`). Tasks hold no global state: everything
a case needs travels in its arguments, and the FMUs reach the worker once, as
bytes, through the :class:`FmuFiles` worker plugin (no shared file system).
"""
from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from distributed import WorkerPlugin, get_worker

from .direct import simulate_direct
from .master import SimulationError
from .scenarios import build_scenario
from .sweep_metrics import SeriesMetrics, result_metrics
from .sweep_spec import Case, SweepSpec

__all__ = [
    "BACKENDS",
    "FAILURES",
    "Backend",
    "CaseResult",
    "FmuBundle",
    "FmuFiles",
    "direct_backend",
    "fmu_backend",
    "run_task",
    "simulate_case",
]

# what a case may raise and still be a result (a singular pose, a diverging run, a refused FMU call)
FAILURES = (ValueError, ArithmeticError, SimulationError)


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case: its metrics, or why it failed.

    Attributes
    ----------
    case : int
        :attr:`Case.index`.
    failed : bool
    reason : str
        ``"ExceptionType: message"`` of a failed case, ``""`` otherwise.
    metrics : SeriesMetrics or None
        ``None`` for a failed case.
    trace : (m, 1 + k) array or None
        ``time`` and the spec's trace columns, every ``traces.every``-th sample.
    """

    case: int
    failed: bool
    reason: str = ""
    metrics: SeriesMetrics | None = None
    trace: np.ndarray | None = None


@dataclass(frozen=True)
class FmuBundle:
    """The FMU files of a sweep, by content: ``names`` (file names) and the ``digest`` of their bytes."""

    names: tuple
    digest: str

    @staticmethod
    def of(blobs: dict) -> FmuBundle:
        h = hashlib.sha256()
        for name in sorted(blobs):
            h.update(name.encode())
            h.update(hashlib.sha256(blobs[name]).digest())
        return FmuBundle(tuple(sorted(blobs)), h.hexdigest())

    def directory(self, local_directory) -> Path:
        """Where a worker with this local directory keeps the files."""
        return Path(local_directory) / f"cosim-fmus-{self.digest[:16]}"

    def paths(self) -> dict:
        """File name -> path, on the worker this task runs on."""
        d = self.directory(get_worker().local_directory)
        return {name: d / name for name in self.names}


class FmuFiles(WorkerPlugin):
    """Writes the sweep's FMU files into each worker's local directory once, as it joins.

    The scheduler keeps the plugin, so a worker that restarts (after a crash) or
    joins later gets the files too; ``teardown`` removes them.
    """

    def __init__(self, blobs: dict):
        self.blobs = dict(blobs)
        self.bundle = FmuBundle.of(self.blobs)

    def setup(self, worker) -> None:
        d = self.bundle.directory(worker.local_directory)
        d.mkdir(parents=True, exist_ok=True)
        for name, data in self.blobs.items():
            tmp = d / f".{name}.tmp"
            tmp.write_bytes(data)
            os.replace(tmp, d / name)

    def teardown(self, worker) -> None:
        shutil.rmtree(self.bundle.directory(worker.local_directory), ignore_errors=True)


def case_result(spec: SweepSpec, index: int, result: np.ndarray, tau_max) -> CaseResult:
    """Metrics (and the decimated trace) of one finished run; a non-finite run counts as failed."""
    m = result_metrics(result, tau_max, spec.settle_band, spec.settle_from)
    if not np.isfinite(m.max_dev_norm):
        return CaseResult(index, True, "diverged: non-finite tip deviation")
    trace = None
    if spec.traces is not None:
        k = spec.traces.every
        trace = np.column_stack([result["time"][::k]] + [result[c][::k] for c in spec.traces.columns])
    return CaseResult(index, False, "", m, trace)


def simulate_case(spec: SweepSpec, case: Case, simulate: Callable) -> CaseResult:
    """Build the case's scenario, ``simulate(scenario)`` it, and reduce it; :data:`FAILURES` become results."""
    try:
        sc = build_scenario(spec.scenario, spec.payload, dict(case.overrides))
        result = simulate(sc)
    except FAILURES as exc:
        return CaseResult(case.index, True, f"{type(exc).__name__}: {exc}")
    return case_result(spec, case.index, result, sc.plant.tau_max)


def direct_backend(spec: SweepSpec, cases, bundle: FmuBundle | None) -> list[CaseResult]:
    """Each case through :func:`cosim.direct.simulate_direct`."""
    return [simulate_case(spec, c, simulate_direct) for c in cases]


def fmu_backend(spec: SweepSpec, cases, bundle: FmuBundle) -> list[CaseResult]:
    """Each case through the FMUs (FMPy master, Gauss-Seidel), with the spec's unit swaps."""
    from .build import CORE
    from .systems import scenario_system, simulate_fmus

    paths = bundle.paths()
    fmus = {stem: paths[f"{stem}.fmu"] for stem in CORE}
    swap = {key.split(".")[0]: paths[f"swap-{key}"] for key in spec.swaps}

    def simulate(sc):
        return simulate_fmus(sc, "gauss-seidel", scenario_system(sc, fmus=fmus, swap=swap))

    return [simulate_case(spec, c, simulate) for c in cases]


@dataclass(frozen=True)
class Backend:
    """A backend: its function, how many cases a task holds, and whether it needs the FMU files."""

    name: str
    run: Callable
    cases_per_task: int = 1
    needs_fmus: bool = False


BACKENDS = {"direct": Backend("direct", direct_backend),
            "fmu": Backend("fmu", fmu_backend, needs_fmus=True)}


def run_task(backend: Backend, spec: SweepSpec, cases: tuple, bundle: FmuBundle | None) -> list[CaseResult]:
    """One Dask task: a chunk of cases through ``backend`` (a top-level function: no state but its arguments)."""
    return backend.run(spec, cases, bundle)
