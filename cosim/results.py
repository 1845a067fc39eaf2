"""Results of a run: the observers that see it (:class:`Observer`, :func:`observing`, :class:`StopRequest`), the
three that record or show it (:class:`MemoryRecorder`, :class:`ResultWriter`, :class:`ProgressBar`), and result
files (CSV, Parquet) that are complete or say they are not (``docs/cosim.md``, "Result files").

May import: :mod:`cosim.progress`, :mod:`fmu_common.files`.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib.recfunctions import structured_to_unstructured

from fmu_common.files import AtomicFile, new_file_mode

from .progress import Progress

__all__ = ["FORMATS", "MAX_STEPS", "MAX_MEMORY_BYTES", "Observer", "MemoryRecorder",
           "ResultWriter", "ProgressBar", "Columns", "plot_result",
           "observing", "StopRequest", "RunInterrupted", "IncompleteResultError",
           "ResultSizeError", "ResultFileError", "incomplete_path", "write_result", "read_result", "write_csv",
           "read_csv", "check_memory", "new_file_mode", "remove_stale_temporaries"]


FORMATS = ("csv", "parquet")
MAX_STEPS = 10**8                   # communication steps of one run (1e8 steps of 1 ms: 28 hours simulated)
MAX_MEMORY_BYTES = 2 << 30          # a result held in memory: at most 2 GiB
INCOMPLETE_MARK = "# INCOMPLETE:"   # the last line of an incomplete CSV
_PARQUET_KEY = b"cosim.incomplete"  # the schema metadata key of an incomplete Parquet file


class IncompleteResultError(ValueError):
    """The file holds the result of a run that failed or was interrupted; ``reason`` says why."""

    def __init__(self, path, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path} is an incomplete result ({reason}); read_result(..., allow_incomplete=True) "
                         f"reads it anyway")


class ResultSizeError(ValueError):
    """A result too large to be held in memory."""


class ResultFileError(ValueError):
    """The result file cannot be created where it was asked for."""


def check_memory(n_rows: int, n_columns: int) -> None:
    """Raise :class:`ResultSizeError` if ``n_rows x n_columns`` doubles exceed :data:`MAX_MEMORY_BYTES`."""
    need = 8 * n_rows * n_columns
    if need > MAX_MEMORY_BYTES:
        raise ResultSizeError(f"{n_rows} rows x {n_columns} columns need {need / 2**30:.1f} GiB in memory "
                              f"(at most {MAX_MEMORY_BYTES / 2**30:.0f} GiB): stream the result to a file "
                              f"(cosim.results.ResultWriter) or shorten the run")


def incomplete_path(path) -> Path:
    """``dir/exp2.csv -> dir/exp2.incomplete.csv``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.incomplete{path.suffix}")


def _structured(data: np.ndarray, names) -> np.ndarray:
    """The C-contiguous float array ``data`` (rows x names) viewed as a structured array (no copy)."""
    return data.view(np.dtype([(n, np.float64) for n in names])).reshape(data.shape[0])


class Observer:
    """What a run tells its observers (every method does nothing here)."""

    def started(self, names: Sequence[str], n_rows: int) -> None:
        """The columns (``time`` first) and the number of rows of a complete run."""

    def observe(self, time: float, values: Sequence[float]) -> None:
        """One communication point: its time and the recorded values (valid during the call only: a run
        may pass a view of its own buffer, so an observer copies what it keeps)."""

    def observe_rows(self, rows: np.ndarray) -> None:
        """Consecutive communication points at once: a 2-D float array, one row each, time in column 0
        (valid during the call only). Here: :meth:`observe` row by row."""
        for row in rows:
            self.observe(float(row[0]), row[1:])

    def finished(self) -> None:
        """The run completed every step."""

    def failed(self, reason: str) -> None:
        """The run stopped early (an error or an interruption) after the last observed point."""


class RunInterrupted(RuntimeError):
    """The run was asked to stop (a signal) at communication point ``time``."""

    def __init__(self, reason: str, time: float | None = None):
        self.reason, self.time = reason, time
        super().__init__(reason if time is None else f"{reason} at t = {time:.16g} s")


@dataclass
class StopRequest:
    """Set ``reason`` (e.g. from a signal handler) to stop a run at the next communication point.

    The run stops between two steps, never inside an FMU call, so every unit is
    left in a state that can be terminated and freed.
    """

    reason: str | None = None
    signum: int | None = None          # the signal that asked, if one did


@contextmanager
def observing(observers: Sequence[Observer], names: Sequence[str], n_rows: int) -> Iterator[list]:
    """A run as its observers see it: ``started`` on each, the block (which calls the yielded
    ``observe`` functions), then ``finished`` on each, or ``failed(reason)`` on each if the block
    raises (an interruption included), the exception going on."""
    try:
        for obs in observers:
            obs.started(names, n_rows)
        yield [obs.observe for obs in observers]
    except BaseException as exc:
        reason = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        for obs in observers:
            obs.failed(reason)
        raise
    for obs in observers:
        obs.finished()


class MemoryRecorder(Observer):
    """The whole result in one preallocated array; :meth:`result` is a structured view of it."""

    def started(self, names, n_rows):
        check_memory(n_rows, len(names))
        self.names, self._data, self._n = tuple(names), np.empty((n_rows, len(names))), 0

    def observe(self, time, values):
        row = self._data[self._n]
        row[0] = time
        row[1:] = values
        self._n += 1

    def observe_rows(self, rows):
        self._data[self._n:self._n + len(rows)] = rows
        self._n += len(rows)

    def result(self) -> np.ndarray:
        """The rows observed so far, columns :attr:`names`."""
        return _structured(self._data[:self._n], self.names)


class ProgressBar(Observer):
    """A run's steps as :class:`cosim.progress.Progress` (after the first second)."""

    def __init__(self, label: str = "run") -> None:
        self.enabled = True
        self.label = label
        self._progress = None            # until started (another observer may fail before)

    def started(self, names, n_rows):
        self._progress, self._n = Progress(self.label, max(n_rows - 1, 1), "steps", delay=1.0), -1

    def observe(self, time, values):
        self._n += 1
        if not self._n % 64:
            self._progress.update(self._n)

    def observe_rows(self, rows):
        self._n += len(rows)
        self._progress.update(self._n)

    def finished(self):
        if self._progress is not None:
            self._progress.close()

    def failed(self, reason):
        if self._progress is not None:
            self._progress.close()


class Columns(Observer):
    """Passes only ``columns`` (and ``time``, first) of a run on to ``observer`` (``run --columns``).

    Raises :class:`ValueError` at ``started`` naming a column the run does not record.
    """

    def __init__(self, observer: Observer, columns: Sequence[str]) -> None:
        self.observer, self.columns = observer, [c for c in columns if c != "time"]

    def started(self, names, n_rows):
        names = list(names)
        unknown = [c for c in self.columns if c not in names]
        if unknown:
            raise ValueError(f"--columns: no column {', '.join(map(repr, unknown))} in this run; columns: "
                             f"{', '.join(names[1:])}")
        self._index = [names.index(c) - 1 for c in self.columns]
        self._rows = [0] + [i + 1 for i in self._index]
        self.observer.started(["time", *self.columns], n_rows)

    def observe(self, time, values):
        self.observer.observe(time, np.asarray(values)[self._index])

    def observe_rows(self, rows):
        self.observer.observe_rows(np.ascontiguousarray(rows[:, self._rows]))

    def finished(self):
        self.observer.finished()

    def failed(self, reason):
        self.observer.failed(reason)


def plot_result(result: np.ndarray, columns: Sequence[str] | None = None, out=None):
    """One subplot per column of ``result`` against ``time`` (matplotlib), saved to ``out`` if given.

    Parameters
    ----------
    result : numpy structured array
        As :func:`read_result` returns it (``time`` first).
    columns : list of str, optional
        The columns to plot; default: every column but ``time``.
    out : path, optional
        A PNG (or any format matplotlib writes, by its suffix).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    KeyError
        Naming a column ``result`` does not have.
    """
    import matplotlib

    if out is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result.dtype.names)
    columns = [c for c in names if c != "time"] if not columns else list(columns)
    unknown = [c for c in columns if c not in names]
    if unknown:
        raise KeyError(f"no column {', '.join(map(repr, unknown))}; columns: {', '.join(names[1:])}")
    fig, axes = plt.subplots(len(columns), 1, sharex=True, squeeze=False, figsize=(8, 1.2 + 1.6 * len(columns)))
    for ax, c in zip(axes[:, 0], columns):
        ax.plot(result["time"], result[c])
        ax.set_ylabel(c)
        ax.grid(True)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    if out is not None:
        fig.savefig(out)
        plt.close(fig)
    return fig


def remove_stale_temporaries(path) -> list[str]:
    """Remove the temporary files of ``path`` (``.NAME.PID.XXXX.tmp``) whose writing process is gone (a run
    that was killed, SIGKILL or a power cut), and say so on stderr; a file of another format (no process
    id in its name) is reported, not removed. Returns the messages."""
    path = Path(path)
    said = []
    for tmp in sorted(path.parent.glob(f".{path.name}.*.tmp")):
        pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
        if not pid.isdigit():
            said.append(f"{tmp}: a temporary result of an earlier run (remove it if no run is writing it)")
            continue
        if int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
            continue                                  # its run is still writing it
        except ProcessLookupError:
            pass
        except PermissionError:                       # a process of another user has that id
            continue
        try:
            tmp.unlink()
            said.append(f"{tmp}: removed the temporary result of a run that was killed (process {pid})")
        except OSError as exc:
            said.append(f"{tmp}: a temporary result of a killed run, not removed ({exc.strerror})")
    for message in said:
        sys.stderr.write(message + "\n")
    return said


class ResultWriter(Observer):
    """Streams a run to ``path`` (CSV or Parquet) in chunks; complete atomically, or marked incomplete.

    Parameters
    ----------
    path : path of the complete result, e.g. ``results/exp2.csv``
    format : {"csv", "parquet"}
    chunk_rows : int, optional
        Rows buffered before they are written (the memory used, whatever the run's length): by
        default 4,096 for CSV and 65,536 for Parquet (one row group each, 11.5 MB for 22 columns).

    Attributes
    ----------
    written : Path or None
        After the run: ``path``, or :func:`incomplete_path` of it if the run failed.
    rows : int
        Rows written.
    last_time : float or None
        Time of the last row.
    """

    def __init__(self, path, format: str = "csv", chunk_rows: int | None = None) -> None:
        if format not in FORMATS:
            raise ValueError(f"format must be one of {FORMATS}, got {format!r}")
        chunk_rows = (4096 if format == "csv" else 65536) if chunk_rows is None else chunk_rows
        self.path, self.format, self.chunk_rows = Path(path), format, int(chunk_rows)
        self.written, self.rows, self.last_time = None, 0, None
        self._file = self._parquet = None

    # ------------------------------------------------------------------ observer
    def started(self, names, n_rows):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.names, self.n_rows = tuple(names), n_rows
        self._schema = pa.schema([(n, pa.float64()) for n in self.names])
        self._buf, self._n = np.empty((self.chunk_rows, len(self.names))), 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.stale = remove_stale_temporaries(self.path)
            self._out = AtomicFile(self.path)
        except OSError as exc:
            raise ResultFileError(f"cannot write the result {self.path}: {exc.strerror or exc}") from None
        self._file = self._out.file
        if self.format == "csv":
            self._file.write((",".join(self.names) + "\n").encode())
        else:
            self._parquet = pq.ParquetWriter(self._file, self._schema)

    def observe(self, time, values):
        row = self._buf[self._n]
        row[0] = time
        row[1:] = values
        self._n += 1
        if self._n == self.chunk_rows:
            self._flush()

    def observe_rows(self, rows: np.ndarray) -> None:
        """Many rows at once (a 2-D float array, columns :attr:`names`), after the rows buffered."""
        i = 0
        while i < len(rows):
            k = min(self.chunk_rows - self._n, len(rows) - i)
            self._buf[self._n:self._n + k] = rows[i:i + k]
            self._n, i = self._n + k, i + k
            if self._n == self.chunk_rows:
                self._flush()

    def write_all(self, result: np.ndarray) -> Path:
        """A whole structured array as one run: complete, or marked incomplete if writing is interrupted."""
        self.started(result.dtype.names, len(result))
        try:
            for a in range(0, len(result), self.chunk_rows):
                self.observe_rows(structured_to_unstructured(result[a:a + self.chunk_rows], dtype=np.float64))
        except BaseException as exc:
            self.failed(f"{type(exc).__name__}: {exc}")
            raise
        self.finished()
        return self.path

    def finished(self):
        self._close()
        self.written = self._out.commit()
        incomplete_path(self.path).unlink(missing_ok=True)

    def failed(self, reason):
        if self._file is None:          # never started
            return
        self._flush()
        reason = " ".join(reason.split())
        at = f"t = {self.last_time!r} s" if self.last_time is not None else "before the first row"
        why = f"{reason}; {self.rows} of {self.n_rows} rows, the last at {at}"
        self._close(why)
        if self.format == "parquet":    # the metadata was written with the schema: copy with it, row group by row group
            self._mark_parquet(why)
        self.written = self._out.commit(incomplete_path(self.path))

    def _mark_parquet(self, why: str) -> None:
        """Replace :attr:`_out` with a copy of its rows whose schema says ``why`` (another temporary file of
        :attr:`path`, so that a killed run's is found as the first one is: :func:`remove_stale_temporaries`)."""
        import pyarrow.parquet as pq

        src = pq.ParquetFile(self._out.tmp)
        schema = src.schema_arrow.with_metadata({_PARQUET_KEY: why.encode()})
        try:
            marked = AtomicFile(self.path)
            try:
                with pq.ParquetWriter(marked.file, schema) as out:
                    for i in range(src.num_row_groups):
                        out.write_table(src.read_row_group(i).replace_schema_metadata(schema.metadata))
            except BaseException:
                marked.discard()
                raise
        finally:
            src.close()
        self._out.discard()
        self._out = marked

    # ------------------------------------------------------------------ writing
    def _flush(self):
        if self._n:
            self._write(self._buf[:self._n])
            self._n = 0

    def _write(self, data: np.ndarray):
        import pyarrow as pa
        import pyarrow.csv as pa_csv

        table = pa.Table.from_arrays([pa.array(np.ascontiguousarray(data[:, j])) for j in range(data.shape[1])],
                                     schema=self._schema)
        if self.format == "csv":
            pa_csv.write_csv(table, self._file, pa_csv.WriteOptions(include_header=False))
        else:
            self._parquet.write_table(table)
        self.rows += data.shape[0]
        self.last_time = float(data[-1, 0])

    def _close(self, incomplete_reason: str | None = None):
        try:
            self._flush()
            if self._parquet is not None:
                self._parquet.close()
            if incomplete_reason is not None and self.format == "csv":
                self._file.write(f"{INCOMPLETE_MARK} {incomplete_reason}\n".encode())
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()


def write_result(path, result: np.ndarray, format: str = "csv") -> Path:
    """Write a structured array (``time`` first) to ``path`` atomically; returns ``path``."""
    return ResultWriter(path, format).write_all(result)


def write_csv(path, result: np.ndarray) -> Path:
    """:func:`write_result` as CSV."""
    return write_result(path, result, "csv")


def _incomplete_reason(path: Path, fmt: str) -> tuple[str | None, bytes | None]:
    """(reason or None, the CSV text without its trailer)."""
    if fmt == "parquet":
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
        return (meta[_PARQUET_KEY].decode() if _PARQUET_KEY in meta else None), None
    data = path.read_bytes()
    body = data.rstrip(b"\n")
    last = body[body.rfind(b"\n") + 1:]
    if last.startswith(INCOMPLETE_MARK.encode()):
        return last[len(INCOMPLETE_MARK):].decode(errors="replace").strip(), body[:body.rfind(b"\n") + 1]
    return None, data


def read_result(path, allow_incomplete: bool = False) -> np.ndarray:
    """Read a result file (CSV or Parquet, by its suffix) into a structured array.

    Returns
    -------
    numpy structured array
        One record per communication point, one float64 field per column, ``time`` first:
        ``r["time"]``, ``r["plant.p[3]"]`` are 1-D arrays (``r.dtype.names`` lists the columns).

    Raises
    ------
    IncompleteResultError
        The file is marked incomplete (its name or its content) and ``allow_incomplete`` is false.
    """
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    path = Path(path)
    fmt = "parquet" if path.suffix == ".parquet" else "csv"
    reason, text = _incomplete_reason(path, fmt)
    if reason is None and path.stem.endswith(".incomplete"):
        reason = "named incomplete"
    if reason is not None and not allow_incomplete:
        raise IncompleteResultError(path, reason)
    if fmt == "parquet":
        table = pq.read_table(path)
    else:
        header = text.split(b"\n", 1)[0].decode().strip()
        names = [n.strip('"') for n in header.split(",")]
        table = pa_csv.read_csv(pa.BufferReader(text), convert_options=pa_csv.ConvertOptions(
            column_types={n: pa.float64() for n in names}))
    names = table.column_names
    data = np.empty((table.num_rows, len(names)))
    for j, n in enumerate(names):
        data[:, j] = table.column(n).to_numpy()
    return _structured(data, names)


def read_csv(path, allow_incomplete: bool = False) -> np.ndarray:
    """:func:`read_result` of a CSV file."""
    return read_result(path, allow_incomplete)
