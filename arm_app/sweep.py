"""Parameter sweeps and Monte Carlo studies on Dask distributed: :func:`run_sweep` (``python -m cosim sweep SPEC
--out DIR``) runs the cases of a spec (:mod:`arm_app.sweep_spec`) as futures and writes them as they finish;
:func:`read_results` reads them back. The result files, the manifest, resuming and what happens to a case that
kills its worker: ``docs/sweeps.md``.

Imports: :mod:`fmu_common.files`, :mod:`fmu_plant.arm`, :mod:`cosim.progress`, the sweep modules of
:mod:`arm_app` (and :mod:`arm_app.build` for the FMU backend), Dask distributed, pyarrow.

Example
-------
>>> from arm_app.sweep import run_sweep, read_results
>>> from arm_app.sweep_spec import load_spec
>>> report = run_sweep(load_spec("examples/sweep_small.toml"), "results/sweep_small", workers=2)
>>> table = read_results("results/sweep_small")       # a pyarrow.Table, one row per case
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

from fmu_plant.arm import InvalidParameterError

from fmu_common.files import atomic_write

from cosim.progress import Progress

from .sweep_spec import (
    Case,
    SpecError,
    SweepSpec,
    expand_cases,
    load_spec,
    rerun_command,
)

__all__ = ["ResultStore", "SchedulerError", "SweepOutputError", "SweepReport", "add_parser", "main", "open_client",
           "read_results", "run_sweep"]


class SweepOutputError(InvalidParameterError):
    """The output folder holds another sweep, or a sweep that ``--resume`` was not asked to continue."""


class SchedulerError(InvalidParameterError):
    """No Dask scheduler answers at the address given."""


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
    n_cases : int
        Cases of the spec.
    n_skipped : int
        Already on disk (``resume``).
    n_run, n_failed : int
        Run now, and of them failed (their ``reason`` is in the results).
    wall_s : float
    dashboard : str or None
        The Dask dashboard's address.
    complete : bool
        Every case of the spec is on disk.
    """

    out: Path
    n_cases: int
    n_skipped: int
    n_run: int
    n_failed: int
    wall_s: float
    dashboard: str | None
    complete: bool


def _digest(spec: SweepSpec) -> str:
    return hashlib.sha256(json.dumps(dataclasses.asdict(spec), sort_keys=True, default=repr).encode()).hexdigest()


class ResultStore:
    """The output folder of a sweep: the manifest, and one Parquet file per batch of finished cases.

    ``cases-NNNNN.parquet`` holds a row per case (``case``, ``sample``, ``seed``, the
    varied parameters, the metrics, ``failed``, ``reason``); with traces,
    ``traces-NNNNN.parquet`` holds their samples and is written first, so a cases
    file never refers to a missing trace.
    """

    def __init__(self, out, spec: SweepSpec, cases: list[Case], resume: bool):
        self.out, self.spec = Path(out), spec
        self.by_index = {c.index: c for c in cases}
        self.digest = _digest(spec)
        self.pending: list = []
        manifest = self.out / "manifest.json"
        if not manifest.exists() and any(self.out.glob("cases-*.parquet")):
            raise SweepOutputError(f"{self.out} holds sweep results without a manifest; choose another --out")
        if manifest.exists():
            old = json.loads(manifest.read_text())
            if not resume:
                raise SweepOutputError(f"{self.out} already holds a sweep "
                                       f"({'complete' if old.get('complete') else 'incomplete'}); "
                                       f"pass --resume to continue it, or choose another --out")
            if old.get("spec_digest") != self.digest:
                raise SweepOutputError(f"{self.out} holds a sweep of another spec; --resume needs the same spec")
        files = sorted(self.out.glob("cases-*.parquet"))
        for orphan in self.out.glob("traces-*.parquet"):      # a traces file whose cases file never came
            if not (self.out / orphan.name.replace("traces-", "cases-")).exists():
                orphan.unlink()
        self.done = set(read_results(self.out, columns=["case"]).column("case").to_pylist()) if files else set()
        self.seq = 1 + max((int(f.stem.split("-")[1]) for f in files), default=-1)

    def write_manifest(self, complete: bool) -> None:
        """``manifest.json``: the spec, its digest, and whether every case is on disk (creates the folder)."""
        self.out.mkdir(parents=True, exist_ok=True)
        body = json.dumps({"spec_digest": self.digest, "n_cases": self.spec.n_cases, "complete": complete,
                           "spec": dataclasses.asdict(self.spec)}, indent=1, default=repr)
        atomic_write(self.out / "manifest.json", lambda p: p.write_text(body))

    def add(self, results) -> None:
        """Queue finished cases; a full batch (``cases_per_file``) is written at once."""
        self.pending += results
        while len(self.pending) >= self.spec.cases_per_file:
            self.flush(self.spec.cases_per_file)

    def flush(self, n: int | None = None) -> None:
        """Write ``n`` (default: all) queued cases as one file."""
        import pyarrow.parquet as pq

        batch, self.pending = self.pending[:n], self.pending[len(self.pending) if n is None else n:]
        if not batch:
            return
        name = f"{self.seq:05d}.parquet"
        self.seq += 1
        if self.spec.traces is not None:
            atomic_write(self.out / f"traces-{name}", lambda p: pq.write_table(self._traces(batch), p))
        atomic_write(self.out / f"cases-{name}", lambda p: pq.write_table(self._cases(batch), p))
        self.done.update(r.case for r in batch)

    def _cases(self, batch):
        import pyarrow as pa

        cases = [self.by_index[r.case] for r in batch]
        cols = {"case": pa.array([c.index for c in cases], pa.int64()),
                "sample": pa.array([c.sample for c in cases], pa.int64()),
                "seed": pa.array([c.seed for c in cases], pa.uint64())}
        for k, p in enumerate(self.spec.parameters):
            cols[p.name] = pa.array([c.values[k][1] for c in cases])
        values = [None if r.metrics is None else r.metrics.columns(self.spec.axes) for r in batch]
        columns_of = self.spec.columns_of           # the scenario's arm's: one column per task axis and joint
        for group in self.spec.metrics:
            for col in columns_of[group]:
                cols[col] = pa.array([math.nan if v is None else float(v[col]) for v in values], pa.float64())
        cols["failed"] = pa.array([r.failed for r in batch], pa.bool_())
        cols["reason"] = pa.array([r.reason for r in batch], pa.string())
        return pa.table(cols)

    def _traces(self, batch):
        import numpy as np
        import pyarrow as pa

        rows = [(r.case, r.trace) for r in batch if r.trace is not None]
        data = np.vstack([t for _, t in rows]) if rows else np.empty((0, 1 + len(self.spec.traces.columns)))
        cols = {"case": pa.array(np.concatenate([np.full(len(t), c) for c, t in rows]) if rows else [], pa.int64())}
        for k, name in enumerate(("time",) + self.spec.traces.columns):
            cols[name] = pa.array(data[:, k], pa.float64())
        return pa.table(cols)


def read_results(out, columns=None, traces: bool = False):
    """All finished cases of the sweep in ``out`` (or its traces) as one ``pyarrow.Table``, sorted by case."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted(Path(out).glob("traces-*.parquet" if traces else "cases-*.parquet"))
    if not files:
        raise SweepOutputError(f"{out} holds no {'traces' if traces else 'cases'} of a sweep")
    table = pa.concat_tables([pq.read_table(f, columns=columns) for f in files])
    return table.sort_by([("case", "ascending")] + ([("time", "ascending")] if traces else []))


def _has_bokeh() -> bool:
    """Whether Dask can serve its dashboard (it needs bokeh, the extra ``dashboard``)."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None, client=None):
    """A ``distributed.Client``: ``client`` itself, one of the ``scheduler`` at ``tcp://HOST:PORT``, or one of a
    new ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1 (closed on exit)."""
    import dask
    from distributed import Client, LocalCluster

    if client is not None:
        yield client
    elif scheduler is not None:
        try:
            c = Client(scheduler)
        except (OSError, ValueError) as exc:              # refused, timed out, or not an address
            raise SchedulerError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler: {exc}") from exc
        with c:
            yield c
    else:
        # a worker that dies while running a case counts once: the case is retried, and a second
        # death marks it failed; one task at a time per worker, so only the running case is suspect
        with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                              "distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0")
        with cluster, Client(cluster) as c:
            yield c


def _backend(spec: SweepSpec, backend):
    from .sweep_worker import BACKENDS, Backend

    if isinstance(backend, Backend):
        return backend
    name = backend or spec.backend
    if name not in BACKENDS:
        raise SpecError(f"backend must be one of {sorted(BACKENDS)}, got {name!r}")
    return BACKENDS[name]


def _fmu_blobs(spec: SweepSpec) -> dict:
    """The FMU files shipped to the workers, by name: the scenario's arm's (built if missing) and the swaps."""
    from .build import ensure_built
    from .sweep_worker import fmu_stems

    stems = fmu_stems(spec)
    built = ensure_built(names=stems)
    blobs = {f"{stem}.fmu": Path(built[stem]).read_bytes() for stem in stems}
    blobs.update({f"swap-{key}": Path(path).read_bytes() for key, path in spec.swaps.items()})
    return blobs


def _execute(client, backend, spec: SweepSpec, cases: list[Case], bundle, store: ResultStore, bar: Progress) -> int:
    """Submit the cases, gather them as they finish, split a lost chunk into single cases; the failures."""
    from distributed import as_completed, wait

    from .sweep_worker import CaseResult, run_task

    held = {}

    def submit(group):
        f = client.submit(run_task, backend, spec, tuple(group), bundle, retries=1, pure=False)
        held[f.key] = group
        return f

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    pending = as_completed([submit(group) for group in backend.tasks(spec, cases, workers)])
    failed = 0
    suspects = []       # single cases lost with their worker, which another case running beside them may have killed

    def record(results) -> None:
        nonlocal failed
        failed += sum(r.failed for r in results)
        store.add(results)
        bar.update(bar.done + len(results))

    lost = {}           # case -> times its result was lost with a worker after it finished (no error of its own)
    for f in pending:
        group = held.pop(f.key)
        if f.status == "finished":
            results = f.result()
        elif f.status != "error" and max(lost.get(c.index, 0) for c in group) < 3:
            for c in group:                       # its result went with a worker that died later: compute it again
                lost[c.index] = lost.get(c.index, 0) + 1
            f.release()
            pending.add(submit(group))
            continue
        elif len(group) > 1:                      # find the case that kills its worker: one per task
            for c in group:
                pending.add(submit([c]))
            continue
        elif f.status == "error" and _worker_lost(f.exception()):
            suspects.append(group[0])
            f.release()
            continue
        else:
            results = [CaseResult(group[0].index, True, _failure(f))]
        f.release()
        record(results)
    for c in suspects:                            # alone on the cluster: a case lost again killed its worker itself
        f = submit([c])
        held.pop(f.key)
        wait(f)
        if f.status == "finished":
            results = f.result()
        else:                                     # KilledWorker, or what the case raised
            results = [CaseResult(c.index, True, _failure(f))]
        f.release()
        record(results)
    return failed


def _failure(f) -> str:
    """Why the task of future ``f`` has no result: its exception, or its state (a result lost again and again)."""
    if f.status != "error":
        return f"the task's result was lost with its workers (state {f.status!r}) three times"
    exc = f.exception()
    return f"{type(exc).__name__}: {exc}"


def _worker_lost(exc) -> bool:
    """Whether a task failed because its worker process died (Dask's KilledWorker), not by an error of its own."""
    from distributed import KilledWorker

    return isinstance(exc, KilledWorker)


def run_sweep(spec, out, *, workers: int | None = None, scheduler: str | None = None, client=None,
              resume: bool = False, progress: bool | None = None, backend=None, echo=print) -> SweepReport:
    """Run every case of ``spec`` on Dask and write the results into ``out``.

    Parameters
    ----------
    spec : SweepSpec or path of a TOML spec
    out : path
        Output folder (``manifest.json``, ``cases-*.parquet``, ``traces-*.parquet``).
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default: the machine's cores).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing cluster (``dask scheduler``, ``dask worker``) instead.
    client : distributed.Client, optional
        An open client to use (and leave open) instead of either.
    resume : bool
        Continue the sweep in ``out`` (same spec): only the cases not on disk run.
    progress : bool, optional
        Progress on stderr: a bar on a terminal, one line every 5 s otherwise; False: none.
    backend : str or arm_app.sweep_worker.Backend, optional
        Overrides ``spec.backend``.
    echo : callable
        Where the dashboard's address and notices go (``print``).

    Returns
    -------
    SweepReport

    Raises
    ------
    SpecError
        The spec cannot run (names the key).
    SweepOutputError
        ``out`` holds another sweep, or a sweep and ``resume`` is false.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    be = _backend(spec, backend)
    t0 = time.perf_counter()
    cases = expand_cases(spec)
    store = ResultStore(out, spec, cases, resume)
    todo = [c for c in cases if c.index not in store.done]
    failed, dashboard = 0, None
    if todo:
        with open_client(workers, scheduler, client) as c:
            dashboard = c.dashboard_link if _has_bokeh() else None
            if dashboard:
                echo(f"dask dashboard: {dashboard}")
            store.write_manifest(complete=False)
            bundle, plugin = None, None
            if be.needs_fmus:
                from .sweep_worker import FmuFiles

                files = FmuFiles(_fmu_blobs(spec))
                bundle, plugin = files.bundle, f"cosim-fmus-{files.bundle.digest[:16]}"
                c.register_plugin(files, name=plugin)
            bar = Progress("sweep", len(todo), "cases", enabled=progress is not False)
            try:
                failed = _execute(c, be, spec, todo, bundle, store, bar)
            finally:
                bar.close()
                store.flush()
                if plugin is not None:
                    c.unregister_worker_plugin(plugin)
    complete = len(store.done) == spec.n_cases
    store.write_manifest(complete)
    return SweepReport(Path(out), spec.n_cases, spec.n_cases - len(todo), len(todo), failed,
                       time.perf_counter() - t0, dashboard, complete)


def add_parser(subparsers, **kwargs) -> None:
    """Register ``python -m cosim sweep`` (``kwargs`` go to ``add_parser``, e.g. ``formatter_class``)."""
    text = "a parameter sweep or Monte Carlo study on Dask (docs/sweeps.md)"
    p = subparsers.add_parser("sweep", help=text, description=text, **kwargs)
    p.add_argument("spec", help="the sweep's TOML spec")
    p.add_argument("--out", help="output folder (Parquet files and manifest.json)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="worker processes of a local cluster (default: cores)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster")
    p.add_argument("--backend", choices=("batched", "direct", "fmu"),
                   help="override the spec's backend (default: the spec's)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: skip the cases on disk")
    p.add_argument("--show-case", type=int, metavar="N", help="print the command that re-runs case N alone, and stop")
    p.set_defaults(func=main)


def main(args) -> int:
    """``python -m cosim sweep``: user errors raise (exit 2 in ``cosim.cli``)."""
    spec = load_spec(args.spec)
    if args.show_case is not None:
        if not 0 <= args.show_case < spec.n_cases:
            raise SpecError(f"--show-case {args.show_case}: the spec has cases 0..{spec.n_cases - 1}")
        case = expand_cases(spec)[args.show_case]
        print(f"# case {case.index}: sample {case.sample}, seed {case.seed}, {dict(case.values)}")
        print(rerun_command(spec, case))
        return 0
    if args.out is None:
        raise SpecError("sweep needs --out DIR (or --show-case N)")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise SpecError(f"--out {args.out}: is a file, not a folder")
    if args.workers is not None and args.workers < 1:
        raise SpecError(f"--workers must be >= 1, got {args.workers}")
    rep = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                    backend=args.backend)
    print(f"{rep.n_run} cases run ({rep.n_failed} failed), {rep.n_skipped} already on disk, "
          f"in {rep.wall_s:.1f} s -> {rep.out} ({'complete' if rep.complete else 'INCOMPLETE'})")
    return 0 if rep.complete else 1
