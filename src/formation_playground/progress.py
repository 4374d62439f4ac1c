"""The progress line of long headless runs, on stderr.

Work that ends within ``delay`` (1 s) prints nothing. Longer work shows a tqdm bar on a terminal
and, in logs and CI (not a terminal), one plain line per 10 %: tqdm redraws with carriage
returns, which a log file would keep as one run-on line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from tqdm import tqdm

from .errors import printable

#: Work that ends sooner than this (s) shows no progress at all.
DELAY = 1.0


class Progress:
    """``Progress(total, label)(done)`` reports ``done`` out of ``total`` (in ``unit``)."""

    def __init__(
        self,
        total: float,
        label: str,
        unit: str = "s",
        stream: TextIO | None = None,
        delay: float = DELAY,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        # the label may be a scenario's name from a file: no escape sequence reaches the terminal
        self.total, self.label, self.unit = float(total), printable(label), unit
        self.stream = sys.stderr if stream is None else stream
        self.delay, self.clock = delay, clock
        self.start = clock()
        self._last_decile = -1
        self._bar: tqdm | None = None
        if self.stream.isatty():
            self._bar = tqdm(
                total=self.total, desc=self.label, unit=unit, file=self.stream, delay=delay,
                dynamic_ncols=True, leave=True,
                bar_format="{desc} {percentage:5.1f}%|{bar}| {n:.4g}/{total:.4g} {unit} "
                "[{elapsed}<{remaining}]",
            )  # fmt: skip

    def __call__(self, done: float) -> None:
        if self._bar is not None:
            self._bar.update(min(done, self.total) - self._bar.n)
            if done >= self.total:
                self._bar.close()
            return
        elapsed = self.clock() - self.start
        if elapsed < self.delay:
            return
        frac = min(1.0, max(0.0, done / self.total)) if self.total > 0 else 1.0
        decile = int(frac * 10)
        if decile > self._last_decile:
            self._last_decile = decile
            print(self._line(done, frac, elapsed), file=self.stream, flush=True)

    def _line(self, done: float, frac: float, elapsed: float) -> str:
        left = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        return (
            f"{self.label}: {frac:6.1%} {done:.4g}/{self.total:.4g} {self.unit}"
            f"  elapsed {elapsed:5.1f} s  left {left:5.1f} s"
        )
