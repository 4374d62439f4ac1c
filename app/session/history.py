"""Sliding windows of the plotted signals, sampled on simulation time (pure ring buffers)."""

from __future__ import annotations

import numpy as np

from formation_playground import Recording

from .snapshot import attitude_error_angle, formation_disagreements

#: Above this many UAVs the per-UAV plots show the max and mean instead of one line per UAV.
MAX_PER_UAV_SERIES = 10


class PlotHistory:
    """The last ``capacity`` samples of t, disagreement, |p_e,i|, f_i and angle(R~_i)."""

    def __init__(self, n: int, capacity: int = 400) -> None:
        self.n = n
        self.capacity = capacity
        self.count = 0
        self._t = np.zeros(capacity)
        self._disagreement = np.zeros(capacity)
        self._tracking = np.zeros((capacity, n))
        self._thrust = np.zeros((capacity, n))
        self._angle = np.zeros((capacity, n))

    def add(self, samples: Recording) -> None:
        """Append the rows of ``samples`` (Simulation.step_sampled's), the oldest first."""
        rows = len(samples.t)
        keep = min(rows, self.capacity)  # more than fit: only the newest are written
        if keep == 0:
            return
        self.count += rows - keep  # the older ones count as added and overwritten
        k = (self.count + np.arange(keep)) % self.capacity
        newest = slice(rows - keep, rows)
        p_e = samples.p_e[newest]
        self._t[k] = samples.t[newest]
        self._disagreement[k] = formation_disagreements(p_e)
        self._tracking[k] = np.linalg.norm(p_e, axis=2)
        self._thrust[k] = samples.thrust[newest]
        self._angle[k] = np.degrees(attitude_error_angle(samples.attitude_error[newest]))
        self.count += keep

    def clear(self) -> None:
        self.count = 0

    def _ordered(self, a: np.ndarray) -> np.ndarray:
        if self.count <= self.capacity:
            return a[: self.count]
        k = self.count % self.capacity
        return np.concatenate([a[k:], a[:k]])

    @property
    def t(self) -> np.ndarray:
        return self._ordered(self._t)

    @property
    def disagreement(self) -> np.ndarray:
        return self._ordered(self._disagreement)

    @property
    def tracking(self) -> np.ndarray:
        return self._ordered(self._tracking)

    @property
    def thrust(self) -> np.ndarray:
        return self._ordered(self._thrust)

    @property
    def attitude_angle(self) -> np.ndarray:
        return self._ordered(self._angle)


def per_uav_series(values: np.ndarray, n: int) -> tuple[list[str], list[np.ndarray]]:
    """Series names and columns for a (T, n) signal: one per UAV, or max/mean for many."""
    if n <= MAX_PER_UAV_SERIES:
        return [f"UAV {i + 1}" for i in range(n)], [values[:, i] for i in range(n)]
    if len(values) == 0:
        return ["max", "mean"], [values[:, 0], values[:, 0]] if values.ndim == 2 else []
    return ["max", "mean"], [values.max(axis=1), values.mean(axis=1)]
