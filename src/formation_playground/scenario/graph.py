"""Undirected communication graphs (section 3.3) as edge lists, and their connectivity.

For an edge list [(i, j), ...] and an odd function sigma,

    sum_j a_ij sigma(x_i - x_j) = sum over edges e = (i, j): +sigma(d_e) at i, -sigma(d_e) at j,

with d_e = x_i - x_j, because sigma(x_j - x_i) = -sigma(x_i - x_j) (controller.add_edge_sums).
(In matrix form that is D sigma(D^T x) with the incidence matrix D.) The cost is O(|E|).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Graph:
    """An undirected graph on ``n`` nodes; ``edges`` is (E, 2) with i != j, each pair once."""

    n: int
    edges: NDArray[np.int64]

    @staticmethod
    def from_edges(n: int, edges: object) -> Graph:
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if e.size:
            if e.min() < 0 or e.max() >= n:
                raise ValueError(f"edge index out of range for {n} nodes")
            if np.any(e[:, 0] == e[:, 1]):
                raise ValueError("self-loop in edge list")
            e = np.unique(np.sort(e, axis=1), axis=0)
        return Graph(n=n, edges=e)

    def components(self) -> int:
        """Number of connected components (1 means connected, Assumption 8)."""
        if self.n == 0:
            return 0
        from scipy.sparse import coo_matrix  # imported here: only the certificate needs it
        from scipy.sparse.csgraph import connected_components

        ones = np.ones(len(self.edges))
        adj = coo_matrix((ones, (self.edges[:, 0], self.edges[:, 1])), shape=(self.n, self.n))
        return int(connected_components(adj, directed=False)[0])

    def is_connected(self) -> bool:
        return self.components() == 1


def topology(kind: str, n: int) -> list[tuple[int, int]]:
    """Edge lists of the standard topologies: chain, ring, star, complete, none."""
    if kind == "chain":
        return [(i, i + 1) for i in range(n - 1)]
    if kind == "ring":
        return [(i, i + 1) for i in range(n - 1)] + ([(n - 1, 0)] if n > 2 else [])
    if kind == "star":
        return [(0, i) for i in range(1, n)]
    if kind == "complete":
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    if kind == "none":
        return []
    raise ValueError(f"unknown topology {kind!r}; expected chain, ring, star, complete or none")


TOPOLOGIES = ("chain", "ring", "star", "complete", "none")
