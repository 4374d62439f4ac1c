"""A dependency-free progress line on stderr for long headless runs."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``Progress(total, label)(done)`` redraws a bar with the rate and the time left.

    On a terminal it redraws in place (at most 10 times a second); elsewhere (logs, CI) it
    prints a line every 10 %.
    """

    def __init__(self, total: float, label: str, unit: str = "s", stream: TextIO | None = None):
        self.total, self.label, self.unit = float(total), label, unit
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self._last_draw = 0.0
        self._last_decile = -1

    def __call__(self, done: float) -> None:
        now = time.perf_counter()
        frac = min(1.0, max(0.0, done / self.total)) if self.total > 0 else 1.0
        if self.tty:
            if now - self._last_draw < 0.1 and frac < 1.0:
                return
            self._last_draw = now
            end = "\n" if frac >= 1.0 else ""
            print("\r" + self._line(done, frac, now), end=end, file=self.stream, flush=True)
        else:
            decile = int(frac * 10)
            if decile > self._last_decile:
                self._last_decile = decile
                print(self._line(done, frac, now), file=self.stream, flush=True)

    def _line(self, done: float, frac: float, now: float) -> str:
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(frac * 30)
        return (
            f"{self.label} [{bar:<30}] {frac:6.1%} {done:.4g}/{self.total:.4g} {self.unit}"
            f"  elapsed {elapsed:5.1f} s  left {eta:5.1f} s"
        )
