"""What a sweep runs on a Dask worker: the backends, and the FMU files sent to the workers.

A backend is one function, ``(spec, cases, bundle) -> list[CaseResult]``, that
runs a chunk of cases on one worker; the client cuts the cases into tasks with
:meth:`Backend.tasks` (chunks of :attr:`Backend.cases_per_task`, or the backend's
own plan: the batched backend keeps cases that share a batch together). Tasks hold no global state: everything
a case needs travels in its arguments, and the FMUs reach the worker once, as
bytes, through the :class:`FmuFiles` worker plugin (no shared file system).

Imports: :mod:`arm_app.batch`, :mod:`arm_app.build`, :mod:`arm_app.direct`, :mod:`arm_app.scenarios`,
:mod:`arm_app.sweep_metrics`, :mod:`arm_app.sweep_spec`, :mod:`arm_app.systems`, :mod:`arm_app.wiring`,
:mod:`cosim.master`, :mod:`fmu_common.files`, distributed, numpy.
"""
from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from distributed import WorkerPlugin, get_worker

from fmu_common.files import atomic_write

from .batch import BATCH_SETTINGS, batch_key, batch_refusal, simulate_batch
from .direct import simulate_direct
from cosim.master import SimulationError
from .scenarios import build_scenario
from .sweep_metrics import SeriesMetrics, result_metrics, series_metrics
from .sweep_spec import Case, SweepSpec

__all__ = [
    "BACKENDS",
    "FAILURES",
    "Backend",
    "CaseResult",
    "FmuBundle",
    "FmuFiles",
    "batched_backend",
    "batched_plan",
    "direct_backend",
    "fmu_backend",
    "fmu_stems",
    "metrics_result",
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
            atomic_write(d / name, lambda tmp, data=data: tmp.write_bytes(data))

    def teardown(self, worker) -> None:
        shutil.rmtree(self.bundle.directory(worker.local_directory), ignore_errors=True)


def metrics_result(index: int, m: SeriesMetrics, trace: np.ndarray | None = None) -> CaseResult:
    """The result of a finished run from its metrics; a non-finite run counts as failed."""
    if not np.isfinite(m.max_dev_norm):
        return CaseResult(index, True, "diverged: non-finite tip deviation")
    return CaseResult(index, False, "", m, trace)


def case_result(spec: SweepSpec, index: int, result: np.ndarray, tau_max) -> CaseResult:
    """Metrics (and the decimated trace) of one finished run (:func:`metrics_result`)."""
    m = result_metrics(result, tau_max, spec.settle_band, spec.settle_from)
    trace = None
    if spec.traces is not None:
        k = spec.traces.every
        trace = np.column_stack([result["time"][::k]] + [result[c][::k] for c in spec.traces.columns])
    return metrics_result(index, m, trace)


def simulate_case(spec: SweepSpec, case: Case, simulate: Callable) -> CaseResult:
    """Build the case's scenario, ``simulate(scenario)`` it, and reduce it; :data:`FAILURES` become results."""
    try:
        sc = build_scenario(spec.scenario, spec.payload, dict(case.overrides))
        result = simulate(sc)
    except FAILURES as exc:
        return CaseResult(case.index, True, f"{type(exc).__name__}: {exc}")
    return case_result(spec, case.index, result, sc.tau_max)


def direct_backend(spec: SweepSpec, cases, bundle: FmuBundle | None) -> list[CaseResult]:
    """Each case through :func:`arm_app.direct.simulate_direct`."""
    return [simulate_case(spec, c, simulate_direct) for c in cases]


def fmu_stems(spec: SweepSpec) -> tuple:
    """The FMUs (file stems) a sweep of ``spec`` runs and ships to its workers: the paper arm's
    (:data:`arm_app.build.CORE`, its joint-space controller included), or the described arm's plant, controller and
    trajectory (:func:`arm_app.wiring.components`: ``Planar2Plant``, ``Planar2Controller``, ``Planar2Trajectory``)."""
    if spec.arm is None:
        from .build import CORE

        return CORE
    from .wiring import components

    return tuple(components(spec.arm).values())


def fmu_backend(spec: SweepSpec, cases, bundle: FmuBundle) -> list[CaseResult]:
    """Each case through the FMUs of the scenario's arm (:func:`fmu_stems`; FMPy master, Gauss-Seidel), with the
    spec's unit swaps."""
    from .systems import scenario_system, simulate_fmus

    paths = bundle.paths()
    fmus = {stem: paths[f"{stem}.fmu"] for stem in fmu_stems(spec)}
    swap = {key.split(".")[0]: paths[f"swap-{key}"] for key in spec.swaps}

    def simulate(sc):
        return simulate_fmus(sc, "gauss-seidel", scenario_system(sc, fmus=fmus, swap=swap))

    return [simulate_case(spec, c, simulate) for c in cases]


def batched_backend(spec: SweepSpec, cases, bundle: FmuBundle | None) -> list[CaseResult]:
    """The cases through :func:`arm_app.batch.simulate_batch`, one batch per :func:`~arm_app.batch.batch_key`.

    The metrics are :func:`~arm_app.sweep_metrics.series_metrics` of the batch's series, all cases at
    once (the function of every backend). Three kinds of case run alone through
    :func:`arm_app.direct.simulate_direct` instead, so that their row is the ``direct`` backend's:
    a case the batch cannot run (:func:`~arm_app.batch.batch_refusal`: a joint-space controller,
    payload estimation, ``solve_ivp``), every case of a spec with ``[traces]`` (the batch records
    the deviation and the torque only), and a case the batch flags as failed (its reason is then
    the scalar simulation's exception, word for word).
    """
    results, groups = {}, {}
    for c in cases:
        try:
            sc = build_scenario(spec.scenario, spec.payload, dict(c.overrides))
        except FAILURES as exc:
            results[c.index] = CaseResult(c.index, True, f"{type(exc).__name__}: {exc}")
            continue
        if spec.traces is not None or batch_refusal(sc):
            results[c.index] = simulate_case(spec, c, simulate_direct)
        else:
            groups.setdefault(batch_key(sc), []).append((c, sc))
    for group in groups.values():
        r = simulate_batch([sc for _, sc in group], every=1)
        with np.errstate(invalid="ignore"):              # a failed case's series is NaN; it runs again below
            m = series_metrics(r.t, r.dev, r.tau, [sc.tau_max for _, sc in group], spec.settle_band,
                               spec.settle_from)
        for k, (c, _) in enumerate(group):
            results[c.index] = (simulate_case(spec, c, simulate_direct) if r.failed[k]
                                else metrics_result(c.index, m.case(k)))
    return [results[c.index] for c in cases]


def _batch_signature(case: Case) -> tuple:
    return tuple((k, v) for k, v in case.overrides if k in BATCH_SETTINGS or k.startswith("trajectory."))


def batched_plan(spec: SweepSpec, cases: list, size: int, workers: int) -> list[list]:
    """The batched backend's tasks: cases that can share a batch, in chunks of at most ``size``
    (a multiple of ``workers`` chunks, their sizes differing by at most one), and every other case alone.

    Cases are grouped by their values of :data:`arm_app.batch.BATCH_SETTINGS` (and ``trajectory.*``),
    and one scenario per group decides; the worker checks each case again, so the plan only
    decides the speed, never a result.
    """
    if spec.traces is not None:
        return [[c] for c in cases]
    groups = {}
    for c in cases:
        groups.setdefault(_batch_signature(c), []).append(c)
    tasks = []
    for signature, group in groups.items():
        try:
            batchable = not batch_refusal(build_scenario(spec.scenario, spec.payload,
                                                         {**spec.scenario_overrides, **dict(signature)}))
        except FAILURES:
            batchable = False
        if not batchable:
            tasks += [[c] for c in group]
            continue
        # as few tasks of at most ``size`` as keep every worker busy, sizes differing by at most one
        parts = min(len(group), max(1, workers) * -(-len(group) // (max(1, workers) * size)))
        n, extra = divmod(len(group), parts)
        starts = [k * n + min(k, extra) for k in range(parts + 1)]
        tasks += [group[a:b] for a, b in zip(starts, starts[1:])]
    return tasks


@dataclass(frozen=True)
class Backend:
    """A backend: its function, how many cases a task holds, whether it needs the FMU files, and
    optionally its own plan of tasks, ``plan(spec, cases, cases_per_task, workers) -> [[Case, ...], ...]``."""

    name: str
    run: Callable
    cases_per_task: int = 1
    needs_fmus: bool = False
    plan: Callable | None = None

    def tasks(self, spec: SweepSpec, cases: list, workers: int) -> list[list]:
        """The cases cut into the tasks of one sweep on ``workers`` workers."""
        if self.plan is not None:
            return self.plan(spec, cases, self.cases_per_task, workers)
        n = max(1, self.cases_per_task)
        return [cases[i:i + n] for i in range(0, len(cases), n)]


BATCH_CASES = 2500       # cases per batched task: the cost per case-step still falls up to a few thousand
BACKENDS = {"batched": Backend("batched", batched_backend, cases_per_task=BATCH_CASES, plan=batched_plan),
            "direct": Backend("direct", direct_backend),
            "fmu": Backend("fmu", fmu_backend, needs_fmus=True)}


def run_task(backend: Backend, spec: SweepSpec, cases: tuple, bundle: FmuBundle | None) -> list[CaseResult]:
    """One Dask task: a chunk of cases through ``backend`` (a top-level function: no state but its arguments)."""
    return backend.run(spec, cases, bundle)
