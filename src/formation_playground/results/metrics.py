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

from ..maths.jets import Array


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
        rows = [  # "UAV k" counts from 1, as the GUI and the paper do
            f"{i + 1:>4} {self.max_error[i]:>10.4f} {self.final_error[i]:>12.2e} "
            f"{self.departure[i]:>10.4f} {self.min_thrust[i]:>9.4f} {self.epsilon[i]:>9.4f}  "
            f"{'yes' if self.thrust_above_epsilon[i] else 'no'}"
            for i in range(len(self.max_error))
        ]
        return "\n".join(head + rows)


#: Up to this many UAVs the disagreement compares every pair (vectorised over time, cheaper
#: than building a hull per sample); above it, only the vertices of the convex hull.
BRUTE_FORCE_MAX_N = 32


def disagreement(p_e: Array, brute_force_max_n: int = BRUTE_FORCE_MAX_N) -> Array:
    """max_ij |p_e,i - p_e,j| for each time: (T,) from (T, n, 3); exact.

    The largest distance in a point set (its diameter) is attained between two vertices of
    its convex hull. For n > ``brute_force_max_n`` each sample builds the hull with qhull
    (scipy.spatial.ConvexHull, O(n log n)) and compares only the hull's vertices pairwise;
    a flat or collinear sample (where qhull has no 3-D hull) is reduced to its plane or line
    first. Small n compare all pairs, O(T n^2) but vectorised. The pairwise step costs
    O(h^2) for h hull vertices: h is small for a cloud of formation errors (about 50 of 20 000
    Gaussian points) and n only in the worst case, every point on a sphere
    (benchmarks/disagreement.py prints both).
    """
    t, n, _ = p_e.shape
    if n <= brute_force_max_n:
        return _disagreement_all_pairs(p_e)
    return np.array([diameter(p_e[k]) for k in range(t)])


def _disagreement_all_pairs(p_e: Array) -> Array:
    t, n, _ = p_e.shape
    out = np.empty(t)
    chunk = max(1, 2_000_000 // max(1, n * n))
    for start in range(0, t, chunk):
        x = p_e[start : start + chunk]
        d = np.linalg.norm(x[:, :, None, :] - x[:, None, :, :], axis=-1)
        out[start : start + chunk] = d.reshape(len(x), -1).max(axis=1)
    return out


def _hull_vertices(points: Array) -> Array:
    """Indices of points that include every vertex of the convex hull of ``points`` (m, d)."""
    from scipy.spatial import ConvexHull, QhullError

    m, d = points.shape
    if m <= d + 1:
        return np.arange(m)
    centred = points - points.mean(axis=0)
    scale = float(np.abs(centred).max())
    if scale == 0.0:
        return np.arange(1)
    # the affine dimension of the set: a flat sample has no d-dimensional hull
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    rank = int((sv > 1e-10 * sv[0]).sum())
    if rank < d:
        if rank == 1:
            x = centred @ vt[0]
            return np.array([int(np.argmin(x)), int(np.argmax(x))])
        return _hull_vertices(centred @ vt[:rank].T)
    try:
        return ConvexHull(points).vertices
    except QhullError:  # nearly flat beyond the rank test: every point is a candidate
        return np.arange(m)


def diameter(points: Array) -> float:
    """max_ij |x_i - x_j| of (m, 3) points, exact: the hull's vertices compared pairwise."""
    v = points[_hull_vertices(np.asarray(points, dtype=float))]
    best = 0.0
    block = max(1, 1_000_000 // len(v))  # rows at a time: about 24 MB of temporaries
    for start in range(0, len(v), block):
        d = v[start : start + block, None, :] - v[None, :, :]
        best = max(best, float(np.einsum("ijk,ijk->ij", d, d).max()))
    return float(np.sqrt(best))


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
