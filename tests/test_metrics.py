"""Metrics against brute-force definitions."""

import itertools

import numpy as np

from formation_playground.metrics import compute, disagreement, settling_time


def test_disagreement_is_the_largest_pairwise_distance():
    p = np.random.default_rng(0).standard_normal((7, 6, 3))
    brute = [
        max(np.linalg.norm(x[i] - x[j]) for i, j in itertools.combinations(range(6), 2)) for x in p
    ]
    assert np.allclose(disagreement(p), brute)


def test_settling_time():
    t = np.linspace(0, 10, 11)
    assert settling_time(t, np.array([5, 4, 3, 2, 0.5, 2, 0.5, 0.1, 0, 0, 0.0]), 1.0) == 6.0
    assert settling_time(t, np.zeros(11), 1.0) == 0.0
    assert settling_time(t, np.r_[np.zeros(10), 2.0], 1.0) is None


def test_departure_and_social_measure():
    t = np.linspace(0, 1, 5)
    p_e = np.zeros((5, 2, 3))
    p_e[:, 0, 0] = [0.0, 0.3, 0.5, 0.2, 0.0]  # starts on its reference, leaves it by 0.5 m
    p_e[:, 1, 0] = [2.0, 1.5, 1.0, 0.5, 0.0]  # the disturbed one: never further than at t = 0
    thrust = np.array([[9.8, 9.0], [9.0, 8.0], [9.5, 9.0], [9.8, 9.8], [9.8, 9.8]])
    m = compute(t, p_e, thrust, np.array([8.5, 8.5]), 0.1, 0.1)
    assert m.departure == [0.5, 0.0]
    assert m.social == 0.25
    assert m.max_error == [0.5, 2.0]
    assert m.min_thrust == [9.0, 8.0]
    assert m.thrust_above_epsilon == [True, False]
    assert m.tracking_time == 1.0
    assert "never" not in m.table()
