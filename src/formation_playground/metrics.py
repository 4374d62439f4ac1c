"""Scalar summaries of a run. Every metric is defined here, in one place, and documented.

- ``formation_time`` (s): the first time after which the formation disagreement
  max_ij |p_e,i - p_e,j| stays below ``metrics.formation_tolerance`` until the end (8);
  null if it never settles.
- ``tracking_time`` (s): the first time after which max_i |p_e,i| stays below
  ``metrics.tracking_tolerance`` until the end (9); null if it never settles.
- ``max_error`` (m, per UAV): max over time of |p_e,i|.
- ``final_error`` (m, per UAV): |p_e,i| at the end.
- ``min_thrust`` (N, per UAV): min over time of f_i.
- ``epsilon`` (N, per UAV): the thrust floor eps_i = f_r,i^min - m_i D_i that Proposition 15
  guarantees (see guarantee.py); negative means that UAV is not certified.
- ``thrust_above_epsilon`` (per UAV): min_thrust >= epsilon (always true where certified).
- ``departure`` (m, per UAV): how much further a UAV strayed from its own reference than it
  started, max_t |p_e,i(t)| - |p_e,i(0)|, clipped at 0. UAVs that start on their reference and
  leave it to meet a disturbed neighbour have a large departure: that is social behaviour.
- ``social``: the mean departure over all UAVs (m); near 0 for non-social behaviour.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .jets import Array


@dataclass(frozen=True)
class Metrics:
    formation_time: float | None
    tracking_time: float | None
    max_error: list[float]
    final_error: list[float]
    min_thrust: list[float]
    epsilon: list[float]
    thrust_above_epsilon: list[bool]
    departure: list[float]
    social: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    def table(self) -> str:
        """A plain-text table for the terminal."""

        def fmt(x: float | None) -> str:
            return "never" if x is None else f"{x:.3f} s"

        head = [
            f"formation time  {fmt(self.formation_time)}",
            f"tracking time   {fmt(self.tracking_time)}",
            f"social measure  {self.social:.4f} m (mean departure from own reference)",
            "",
            f"{'UAV':>4} {'max |p_e|':>10} {'final |p_e|':>12} {'departure':>10} "
            f"{'min f':>9} {'eps':>9}  f >= eps",
        ]
        rows = [
            f"{i:>4} {self.max_error[i]:>10.4f} {self.final_error[i]:>12.2e} "
            f"{self.departure[i]:>10.4f} {self.min_thrust[i]:>9.4f} {self.epsilon[i]:>9.4f}  "
            f"{'yes' if self.thrust_above_epsilon[i] else 'no'}"
            for i in range(len(self.max_error))
        ]
        return "\n".join(head + rows)


def disagreement(p_e: Array) -> Array:
    """max_ij |p_e,i - p_e,j| for each time: (T,) from (T, n, 3); exact, in chunks of time."""
    t, n, _ = p_e.shape
    out = np.empty(t)
    chunk = max(1, 2_000_000 // max(1, n * n))
    for start in range(0, t, chunk):
        x = p_e[start : start + chunk]
        d = np.linalg.norm(x[:, :, None, :] - x[:, None, :, :], axis=-1)
        out[start : start + chunk] = d.reshape(len(x), -1).max(axis=1)
    return out


def settling_time(t: Array, signal: Array, tolerance: float) -> float | None:
    """First time after which ``signal`` stays below ``tolerance``; None if it ends above."""
    above = np.flatnonzero(signal >= tolerance)
    if len(above) == 0:
        return float(t[0])
    last = above[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def compute(
    t: Array,
    p_e: Array,
    thrust: Array,
    epsilon: Array,
    formation_tolerance: float,
    tracking_tolerance: float,
) -> Metrics:
    err = np.linalg.norm(p_e, axis=-1)  # (T, n)
    departure = np.clip(err.max(axis=0) - err[0], 0.0, None)
    min_thrust = thrust.min(axis=0)
    return Metrics(
        formation_time=settling_time(t, disagreement(p_e), formation_tolerance),
        tracking_time=settling_time(t, err.max(axis=1), tracking_tolerance),
        max_error=err.max(axis=0).tolist(),
        final_error=err[-1].tolist(),
        min_thrust=min_thrust.tolist(),
        epsilon=epsilon.tolist(),
        thrust_above_epsilon=(min_thrust >= epsilon).tolist(),
        departure=departure.tolist(),
        social=float(departure.mean()),
    )
