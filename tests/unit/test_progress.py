"""The progress line: silent for short work, one line per 10 % in logs, a tqdm bar on a tty."""

from __future__ import annotations

import io

from formation_playground.progress import Progress


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_work_that_ends_within_a_second_prints_nothing():
    log, clock = io.StringIO(), Clock()
    progress = Progress(10.0, "quick", stream=log, clock=clock)
    for step in range(1, 101):
        clock.now = step * 0.009  # 0.9 s in all
        progress(step * 0.1)
    assert log.getvalue() == ""


def test_a_log_gets_one_line_per_ten_percent_after_the_first_second():
    log, clock = io.StringIO(), Clock()
    progress = Progress(10.0, "long", stream=log, clock=clock)
    for step in range(1, 1001):
        clock.now = step * 0.01  # 10 s in all, 1000 reports
        progress(step * 0.01)
    lines = log.getvalue().splitlines()
    # reports start at 1 s (10 %), then one line per decile: 10 %, 20 %, ..., 100 %
    assert len(lines) == 10
    assert lines[0].startswith("long:  10.0%") and lines[-1].startswith("long: 100.0%")
    assert "left   0.0 s" in lines[-1]


def test_a_terminal_gets_a_bar_that_ends_at_one_hundred_percent():
    terminal = Terminal()
    progress = Progress(4.0, "bar", unit="files", stream=terminal, delay=0.0)
    for done in (1, 2, 3, 4):
        progress(done)
    text = terminal.getvalue()
    assert "bar" in text and "100.0%" in text and "4/4 files" in text
