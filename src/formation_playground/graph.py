"""Undirected communication graphs (section 3.3) as edge lists, and the sums over them.

For an edge list [(i, j), ...] the incidence matrix D (n x E) has D[i, e] = 1 and D[j, e] = -1.
Then D^T x holds the differences x_i - x_j per edge, and for an odd function sigma

    sum_j a_ij sigma(x_i - x_j) = D sigma(D^T x),

because edge (i, j) adds sigma(x_i - x_j) to UAV i and sigma(x_j - x_i) = -sigma(x_i - x_j) to
UAV j. The cost is O(|E|), never O(n^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


@dataclass(frozen=True)
class Graph:
    """An undirected graph on ``n`` nodes; ``edges`` is (E, 2) with i != j, each pair once."""

    n: int
    edges: NDArray[np.int64]
    incidence: sp.csr_matrix

    @staticmethod
    def from_edges(n: int, edges: object) -> Graph:
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        if e.size:
            if e.min() < 0 or e.max() >= n:
                raise ValueError(f"edge index out of range for {n} nodes")
            if np.any(e[:, 0] == e[:, 1]):
                raise ValueError("self-loop in edge list")
            e = np.unique(np.sort(e, axis=1), axis=0)
        k = len(e)
        rows = np.concatenate([e[:, 0], e[:, 1]])
        cols = np.concatenate([np.arange(k), np.arange(k)])
        vals = np.concatenate([np.ones(k), -np.ones(k)])
        d = sp.csr_matrix((vals, (rows, cols)), shape=(n, k))
        return Graph(n=n, edges=e, incidence=d)

    def differences(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """x_i - x_j for every edge (i, j): (E, ...) from (n, ...)."""
        return x[self.edges[:, 0]] - x[self.edges[:, 1]]

    def accumulate(self, per_edge: NDArray[np.float64]) -> NDArray[np.float64]:
        """sum over edges of +value at i and -value at j: (n, 3) from (E, 3)."""
        return np.asarray(self.incidence @ per_edge)

    def degree(self) -> NDArray[np.int64]:
        return np.bincount(self.edges.ravel(), minlength=self.n)

    def components(self) -> int:
        """Number of connected components (1 means connected, Assumption 8)."""
        if self.n == 0:
            return 0
        adj = abs(self.incidence) @ abs(self.incidence).T
        count, _ = sp.csgraph.connected_components(adj, directed=False)
        return int(count)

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
