"""Metrics against brute-force definitions."""

import itertools

import numpy as np

from formation_playground.results.metrics import compute, disagreement, settling_time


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


# ---- the disagreement in O(n log n): the diameter of the convex hull ----------------------
def brute_force_diameter(x: np.ndarray) -> float:
    """The definition, pair by pair (independent of the hull code)."""
    return max(
        (float(np.linalg.norm(x[i] - x[j])) for i, j in itertools.combinations(range(len(x)), 2)),
        default=0.0,
    )


def point_sets(rng: np.random.Generator) -> list[np.ndarray]:
    """Generic and degenerate sets: a ball, a sphere (every point on the hull), a plane, a line,
    coincident points, duplicates, two points, huge and tiny scales."""
    sets = []
    for n in (2, 3, 4, 5, 9, 17, 40):
        ball = rng.standard_normal((n, 3))
        sets += [ball, ball / np.linalg.norm(ball, axis=1, keepdims=True)]
        flat = ball.copy()
        flat[:, 2] = 0.25
        sets.append(flat @ np.linalg.qr(rng.standard_normal((3, 3)))[0])  # a tilted plane
        sets.append(rng.standard_normal((n, 1)) * np.array([1.0, -2.0, 0.5]) + 3.0)  # a line
        sets.append(np.repeat(ball[:1], n, axis=0))  # all in one point
        sets.append(np.concatenate([ball, ball[: n // 2]]))  # duplicates
        sets += [ball * 1e4, ball * 1e-6]
    return sets


def test_hull_diameter_equals_the_brute_force_on_small_sets() -> None:
    from formation_playground.results.metrics import diameter

    for x in point_sets(np.random.default_rng(3)):
        assert np.isclose(diameter(x), brute_force_diameter(x), rtol=1e-12, atol=0), x.shape


def test_disagreement_takes_the_hull_path_above_the_threshold() -> None:
    rng = np.random.default_rng(4)
    p = rng.standard_normal((6, 60, 3))
    p[2, :, 2] = 0.0  # a flat sample among them
    p[3] = 1.5  # a formed one: every UAV at the same offset
    brute = [brute_force_diameter(x) for x in p]
    assert np.allclose(disagreement(p), brute, rtol=1e-12, atol=0)  # default threshold: hull
    assert np.allclose(disagreement(p[:, :8], brute_force_max_n=0),
                       [brute_force_diameter(x) for x in p[:, :8]], rtol=1e-12, atol=0)  # fmt: skip
    assert disagreement(p)[3] == 0.0


def test_the_table_counts_uavs_from_one():
    t = np.linspace(0, 1, 3)
    m = compute(t, np.zeros((3, 4, 3)), np.full((3, 4), 9.8), np.full(4, 8.0), 0.1, 0.1)
    rows = m.table().splitlines()[-4:]
    assert [int(r.split()[0]) for r in rows] == [1, 2, 3, 4]
