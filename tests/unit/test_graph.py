"""Graph sums over edge lists against dense double sums, and Lemma 3."""

import numpy as np
import pytest

from formation_playground.maths.controller import add_edge_sums
from formation_playground.maths.model import Sigma
from formation_playground.maths.saturation import coefficient
from formation_playground.scenario.graph import TOPOLOGIES, Graph, topology


def dense_sum(n, edges, x, sig):
    """sum_j a_ij sigma(x_i - x_j) with a dense symmetric adjacency matrix A."""
    a = np.zeros((n, n))
    for i, j in edges:
        a[i, j] = a[j, i] = 1.0
    out = np.zeros((n, 3))
    for i in range(n):
        for j in range(n):
            out[i] += a[i, j] * sig(x[i] - x[j])
    return out


@pytest.mark.parametrize("kind", TOPOLOGIES)
def test_edge_list_sum_matches_dense_double_sum_and_lemma_3(kind):
    n = 7
    rng = np.random.default_rng(1)
    x = rng.standard_normal((n, 3)) * 3
    edges = topology(kind, n)
    g = Graph.from_edges(n, edges)
    k0, kinf = np.full(len(g.edges), 2.0), np.full(len(g.edges), 0.5)

    def sig(e):
        return 2.0 * 0.5 * e / np.sqrt(0.25 + 4.0 * e @ e)

    ours = np.zeros((n, 3))
    add_edge_sums(0, x, x, x, g.edges.reshape(-1, 2), Sigma(k0, coefficient(k0, kinf)), ours)
    assert np.allclose(ours, dense_sum(n, edges, x, sig))
    # Lemma 3: sum_i sum_j a_ij sigma_ij(x_i - x_j) = 0 for symmetric a and sigma
    assert np.allclose(ours.sum(axis=0), 0.0, atol=1e-12)


def test_duplicate_and_reversed_edges_count_once():
    g = Graph.from_edges(3, [(0, 1), (1, 0), (1, 2), (0, 1)])
    assert g.edges.tolist() == [[0, 1], [1, 2]]


def test_connectivity():
    assert Graph.from_edges(5, topology("chain", 5)).is_connected()
    assert Graph.from_edges(5, topology("star", 5)).is_connected()
    assert not Graph.from_edges(5, [(0, 1), (2, 3), (3, 4)]).is_connected()
    assert Graph.from_edges(5, [(0, 1), (2, 3), (3, 4)]).components() == 2
    assert not Graph.from_edges(3, []).is_connected()
    assert Graph.from_edges(1, []).is_connected()


@pytest.mark.parametrize("edges", [[(0, 3)], [(1, 1)], [(-1, 0)]])
def test_bad_edges_are_rejected(edges):
    with pytest.raises(ValueError):
        Graph.from_edges(3, edges)


def test_topologies_have_the_expected_edge_counts():
    n = 6
    assert len(topology("chain", n)) == n - 1
    assert len(topology("ring", n)) == n
    assert len(topology("star", n)) == n - 1
    assert len(topology("complete", n)) == n * (n - 1) // 2
    assert topology("none", n) == []
    with pytest.raises(ValueError, match="unknown topology"):
        topology("mesh", n)
