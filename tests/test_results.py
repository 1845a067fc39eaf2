"""Results are never lost or faked: streamed to disk, complete atomically or marked incomplete, read back to the bit."""
import os
import re
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from cosim.__main__ import main
from arm_app.direct import simulate_direct
from arm_app.wiring import COLUMNS
from cosim.results import (IncompleteResultError, ResultWriter, incomplete_path, read_result,
                           write_result)
from arm_app.scenarios import build_scenario

ROOT = Path(__file__).resolve().parents[1]
EXTREMES = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1e-300, 2.5e-7, 0.1, 1 / 3, 1e15, 1e16,
            123456789012345678.0, 1.7976931348623157e308, np.inf, -np.inf]


def random_result(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(COLUMNS))) * np.logspace(-12, 12, len(COLUMNS))
    data[:len(EXTREMES), 1] = EXTREMES
    data[len(EXTREMES), 2] = np.nan
    data[:, 0] = np.arange(n) * 1e-3
    return data.view(np.dtype([(c, np.float64) for c in COLUMNS])).reshape(n)


def same_bits(a, b):
    return a.dtype.names == b.dtype.names and all(
        np.array_equal(a[n].view(np.uint64), b[n].view(np.uint64)) for n in a.dtype.names)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_written_result_reads_back_to_the_bit(tmp_path, fmt):
    r = random_result()
    path = write_result(tmp_path / f"r.{fmt}", r, fmt)
    assert same_bits(read_result(path), r)
    assert [p.name for p in tmp_path.iterdir()] == [f"r.{fmt}"]          # no temporary file left


def test_csv_holds_the_shortest_round_trip_text_of_each_double(tmp_path):
    r = random_result(n=20)
    lines = write_result(tmp_path / "r.csv", r).read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    for line, row in zip(lines[1:], r):
        for text, v in zip(line.split(","), row.tolist()):
            assert float(text) == v or (np.isnan(v) and text == "nan")
            # no shorter decimal reads back to the same double: the text has repr's digits
            assert len(text.lstrip("-").replace(".", "").split("e")[0].lstrip("0") or "0") <= \
                len(repr(v).lstrip("-").replace(".", "").split("e")[0].lstrip("0") or "0"), (text, repr(v))


class Boom(RuntimeError):
    pass


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_failed_run_keeps_its_rows_marked_incomplete_and_never_replaces_a_good_file(tmp_path, fmt):
    path = tmp_path / f"exp2.{fmt}"
    good = write_result(path, random_result(seed=1), fmt)
    before = good.read_bytes()
    r = random_result(n=10_000, seed=2)
    w = ResultWriter(path, fmt, chunk_rows=1000)
    w.started(COLUMNS, 20_000)
    for row in r.tolist():
        w.observe(row[0], row[1:])
    w.failed("Boom: the plant exploded")
    assert path.read_bytes() == before                                   # the good file is untouched
    assert w.written == incomplete_path(path) == tmp_path / f"exp2.incomplete.{fmt}"
    with pytest.raises(IncompleteResultError, match=r"Boom: the plant exploded; 10000 of 20000 rows, the last at "
                                                    r"t = 9\.999 s"):
        read_result(w.written)
    assert same_bits(read_result(w.written, allow_incomplete=True), r)
    # a later complete run replaces the good file and removes the stale incomplete one
    write_result(path, r, fmt)
    assert same_bits(read_result(path), r) and not w.written.exists()


def test_a_renamed_incomplete_file_is_still_refused(tmp_path):
    w = ResultWriter(tmp_path / "a.csv")
    w.started(COLUMNS, 10)
    w.observe(0.0, [1.0] * (len(COLUMNS) - 1))
    w.failed("interrupted by SIGTERM")
    os.replace(w.written, tmp_path / "renamed.csv")
    with pytest.raises(IncompleteResultError, match="interrupted by SIGTERM; 1 of 10 rows, the last at t = 0.0 s"):
        read_result(tmp_path / "renamed.csv")


def test_streaming_memory_does_not_grow_with_the_number_of_rows(tmp_path):
    """200,000 rows (35 MB of doubles) go through a 4,096-row buffer: the peak stays near the buffer's size."""
    values = [0.1] * (len(COLUMNS) - 1)
    peaks = {}
    for n in (20_000, 200_000):
        w = ResultWriter(tmp_path / f"{n}.csv")
        tracemalloc.start()
        w.started(COLUMNS, n)
        for i in range(n):
            w.observe(i * 1e-3, values)
        w.finished()
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert len(read_result(w.written)) == n
    assert peaks[200_000] < 4e6 < 8 * 200_000 * len(COLUMNS)
    assert peaks[200_000] < 1.5 * peaks[20_000], peaks


@pytest.mark.parametrize("master, said, reason, rows", [
    ("fmpy", "error: doStep at t = 3.209 failed",
     r"SimulationError: doStep at t = 3\.209 failed: controller: fmi2DoStep failed with status 2 \(discard\)", 3210),
    ("direct", "error: singular pose q = (0, 1.06234, -0.0484701) rad: elbow straight or folded",
     r"SingularPoseError: singular pose q = \(0, 1\.06234, -0\.0484701\) rad", 3209)])
def test_a_run_failing_midway_keeps_what_it_computed(fmus, tmp_path, capsys, master, said, reason, rows):
    """A real failure at t = 3.209 s: the controller meets the stretched elbow (|sin q3| < singular_tol).
    The FMU master has the row of t = 3.209 s (the controller's doStep is what fails); the direct
    simulation stops before it (the control law of that point raises)."""
    settings = ["--set", "trajectory.lift.t_cruise=5", "--set", "plant.m_load=0",
                "--set", "controller.singular_tol=0.05"]
    out = tmp_path / "out"
    assert main(["run", "exp2", "--master", master, "--out", str(out), "--set", "t_end=0.5"] + settings) == 0
    good = (out / "exp2.csv").read_bytes()
    assert main(["run", "exp2", "--master", master, "--out", str(out)] + settings) == 2
    # the progress lines of a slow run (one every few seconds off a terminal) are not the message
    err = "".join(line for line in capsys.readouterr().err.splitlines(keepends=True)
                  if not re.match(r"run: \d+/\d+ steps \(", line))
    last = f"{(rows - 1) * 1e-3:.3f}"
    assert err.startswith(said) and f"{rows} rows computed up to t = {last} s kept in" in err, err
    assert (out / "exp2.csv").read_bytes() == good
    with pytest.raises(IncompleteResultError, match=rf"{reason}.*{rows} of 4001 rows, the last at t = {last} s"):
        read_result(out / "exp2.incomplete.csv")
    partial = read_result(out / "exp2.incomplete.csv", allow_incomplete=True)
    assert len(partial) == rows and partial["time"][-1] == (rows - 1) * 1e-3
    # what was computed, to the bit, up to t = 3.208 s (the torque of t = 3.209 s cannot be computed:
    # the direct simulation raises there)
    sc = build_scenario("exp2", "mass", {"trajectory.lift.t_cruise": 5.0, "plant.m_load": 0.0,
                                         "controller.singular_tol": 0.05, "t_end": 3.208})
    assert same_bits(partial[:3209], simulate_direct(sc))


@pytest.mark.parametrize("master, t_end", [("fmpy", 40), ("direct", 1000)])   # long enough to interrupt
def test_sigterm_mid_run_keeps_the_rows_and_the_previous_result(fmus, tmp_path, master, t_end):
    out = tmp_path / "out"
    assert main(["run", "exp2", "--master", master, "--out", str(out), "--set", "t_end=0.1"]) == 0
    good = (out / "exp2.csv").read_bytes()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", "exp2", "--master", master, "--set",
                             f"t_end={t_end}", "--out", str(out)], cwd=tmp_path, env=env, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while not any(p.stat().st_size > 100_000 for p in out.glob(".exp2.csv.*.tmp")):   # a chunk is on disk
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "interrupted: interrupted by SIGTERM at t = " in err and "Traceback" not in err
    assert (out / "exp2.csv").read_bytes() == good
    assert not list(out.glob(".*.tmp"))
    rows = t_end * 1000 + 1
    with pytest.raises(IncompleteResultError, match=r"RunInterrupted: interrupted by SIGTERM at t = [0-9.]+ s; "
                                                    rf"\d+ of {rows} rows"):
        read_result(out / "exp2.incomplete.csv")
    partial = read_result(out / "exp2.incomplete.csv", allow_incomplete=True)
    assert 4096 <= len(partial) < rows
    t_last = float(partial["time"][-1])
    assert t_last == (len(partial) - 1) * 1e-3
    ref = simulate_direct(build_scenario("exp2", "mass", {"t_end": round(t_last, 3)}))
    assert same_bits(partial, ref)


# ---------------------------------------------------------------------------- the direct simulation streams too
def test_direct_streaming_memory_does_not_grow_with_the_number_of_steps(tmp_path):
    """simulate_direct into a ResultWriter: the peak of traced memory at 50,000 steps is that of 5,000
    (the 4,096-row buffer), far below one copy of the result (8.8 MB); the rows equal the in-memory run."""
    peaks = {}
    for t_end in (5.0, 50.0):
        sc = build_scenario("exp2", "mass", {"t_end": t_end})
        w = ResultWriter(tmp_path / f"{t_end:g}.csv")
        tracemalloc.start()
        assert simulate_direct(sc, observers=[w]) is None
        peaks[t_end] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert w.written == w.path and w.rows == sc.n_steps + 1
    assert peaks[50.0] < 1.5 * peaks[5.0] and peaks[50.0] < 8 * 50_001 * len(COLUMNS) / 2, peaks
    assert same_bits(read_result(tmp_path / "50.csv"), simulate_direct(sc))


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_rows_observed_one_by_one_and_in_blocks_keep_their_order(tmp_path, fmt):
    """The compiled master loop hands over blocks of rows (observe_rows) after a first single row."""
    r = random_result(n=3000, seed=3)
    data = np.asarray(r.tolist())
    w = ResultWriter(tmp_path / f"mixed.{fmt}", fmt, chunk_rows=1000)
    w.started(COLUMNS, len(r))
    w.observe(data[0, 0], data[0, 1:])
    w.observe_rows(data[1:257])                 # within one chunk
    w.observe(data[257, 0], data[257, 1:])
    w.observe_rows(data[258:2900])              # across chunk boundaries
    w.observe_rows(data[2900:])
    w.finished()
    assert w.rows == 3000 and same_bits(read_result(w.written), r)
