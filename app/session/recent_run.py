"""A bounded ring of recent samples, exported as the core's Result npz."""

from __future__ import annotations

import os
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

from formation_playground import Recording, Scenario
from formation_playground.results.result import ARRAYS, Recorder

#: Memory budget per session for the ring (bytes); bounds the sample count for large n.
RING_BYTES = 20_000_000
#: Bytes one sample of one UAV takes in a Recorder row (14 arrays, float64).
_BYTES_PER_UAV = 8 * (6 * 3 + 4 * 9 + 2)


def ring_length(n: int, most: int = 1200, least: int = 50) -> int:
    return int(max(least, min(most, RING_BYTES // (max(n, 1) * _BYTES_PER_UAV))))


class RecentRun:
    """The last samples of one scenario's run (cleared when the scenario changes or resets)."""

    def __init__(self, n: int) -> None:
        self._rows: deque[dict[str, np.ndarray]] = deque(maxlen=ring_length(n))

    def __len__(self) -> int:
        return len(self._rows)

    def clear(self, n: int | None = None) -> None:
        if n is not None:
            self._rows = deque(maxlen=ring_length(n))
        else:
            self._rows.clear()

    def copy(self) -> RecentRun:
        out = RecentRun(1)
        out._rows = deque(self._rows, maxlen=self._rows.maxlen)
        return out

    def add(self, samples: Recording) -> None:
        """Append the rows of ``samples`` (Simulation.step_sampled's), the oldest first."""
        for k in range(len(samples.t)):
            self._rows.append({name: np.array(getattr(samples, name)[k]) for name in ARRAYS})

    def npz_bytes(self, scenario: Scenario) -> bytes:
        """The samples as a Result npz (what ``Result.save`` writes)."""
        rows = list(self._rows)
        if not rows:
            raise ValueError("no samples recorded yet")
        rec = Recorder()
        for name in ARRAYS:
            rec.rows[name] = [r[name] for r in rows]
        result = rec.result(scenario)
        fd, tmp = tempfile.mkstemp(suffix=".npz")
        os.close(fd)
        try:
            result.save(tmp)
            return Path(tmp).read_bytes()
        finally:
            Path(tmp).unlink(missing_ok=True)
