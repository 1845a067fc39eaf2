"""cosim.progress.Progress, the one progress display of runs and sweeps: off a terminal one line every INTERVAL
seconds and one at the end, none during the delay; on a terminal one redrawn bar, its line ended by close()."""
import cosim.progress as progress
from cosim.progress import Progress


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_off_a_terminal_one_line_every_interval_and_one_at_the_end(monkeypatch, capsys):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    p = Progress("sweep", 100, "cases", tty=False)
    for done in range(1, 101):
        clock.t += 0.5                                   # 50 s in all: a line at 0.5, 5.5, ... s and at the end
        p.update(done)
    p.close()
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "sweep: 1/100 cases (1.0 %) after 0 s"
    assert lines[-1] == "sweep: 100/100 cases (100.0 %) after 50 s"
    assert len(lines) == 11


def test_nothing_during_the_delay_and_nothing_when_disabled(monkeypatch, capsys):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    short = Progress("exp2", 4000, "steps", delay=1.0, tty=True)
    clock.t += 0.9
    short.update(4000)
    short.close()
    quiet = Progress("sweep", 10, "cases", enabled=False, tty=False)
    quiet.update(10)
    assert capsys.readouterr().err == ""


def test_on_a_terminal_the_bar_is_redrawn_and_its_line_ended(monkeypatch, capsys):
    clock = Clock()
    monkeypatch.setattr(progress.time, "perf_counter", clock)
    p = Progress("exp2", 10, "steps", tty=True)
    for done in (5, 10):
        clock.t += 1.0
        p.update(done)
    p.close()
    err = capsys.readouterr().err
    assert err == ("\rexp2 [###############...............] 5/10 steps    1.0 s"
                   "\rexp2 [##############################] 10/10 steps    2.0 s\n")
