"""The one progress display of long runs and sweeps (:class:`Progress`). Imports nothing of the project."""
from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress", "on_terminal"]


def on_terminal() -> bool:
    """Whether progress goes to a terminal (stderr is one and ``CI`` is not set)."""
    return sys.stderr.isatty() and not os.environ.get("CI")


class Progress:
    """``done`` of ``total`` ``unit`` on stderr: on a terminal a bar redrawn at most every 0.1 s, otherwise (a
    log, a pipe, CI) one line every :attr:`INTERVAL` seconds and one at the end; nothing during the first
    ``delay`` seconds (a short run shows none).

    Parameters
    ----------
    label : str
        What runs (``exp2``, ``sweep``).
    total : int
        The count at the end.
    unit : str
        What is counted (``steps``, ``cases``).
    delay : float
        Seconds before anything is shown.
    enabled : bool
        False: show nothing.
    """

    INTERVAL = 5.0

    def __init__(self, label: str, total: int, unit: str, delay: float = 0.0, enabled: bool = True,
                 tty: bool | None = None) -> None:
        self.label, self.total, self.unit, self.delay, self.enabled = label, max(int(total), 1), unit, delay, enabled
        self.tty = on_terminal() if tty is None else tty
        self.done, self.t0, self._last, self._shown = 0, time.perf_counter(), -1e300, False

    def update(self, done: int) -> None:
        """``done`` of the total are done (shown if the time has come)."""
        self.done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        end = done >= self.total
        if now - self.t0 < self.delay or (now - self._last < (0.1 if self.tty else self.INTERVAL) and not end):
            return
        self._last, self._shown = now, True
        frac = min(done / self.total, 1.0)
        if self.tty:
            n = int(frac * 30)
            sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {done}/{self.total} {self.unit} "
                             f"{now - self.t0:6.1f} s")
        else:
            sys.stderr.write(f"{self.label}: {done}/{self.total} {self.unit} ({frac * 100:.1f} %) after "
                             f"{now - self.t0:.0f} s\n")
        sys.stderr.flush()

    def close(self) -> None:
        """End the bar's line (a terminal), if one was shown."""
        if self.tty and self._shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
