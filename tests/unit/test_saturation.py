"""sigma functions: values, bounds and exact time derivatives against finite differences; the
jets of order 2 against Leibniz' rule written out."""

import numpy as np
import pytest

from formation_playground.maths import jets
from formation_playground.maths.model import Sigma
from formation_playground.maths.saturation import (
    bound,
    coefficient,
    sigma,
    sigma_acceleration,
    sigma_rate,
)

K0 = np.array([1.0, 0.5, 3.0, 2.0])
KINF = np.array([1.0, 2.0, 0.7, np.inf])  # the last one is the linear sigma
C = coefficient(K0, KINF)


def curve(t):
    """A smooth test signal e(t) (4 rows) with its exact derivatives."""
    w = np.array([1.0, 2.0, 0.5, 1.5])[:, None]
    a = np.array([[1.0, -2.0, 0.5], [0.3, 0.2, -1.0], [2.0, 1.0, 1.0], [-1.0, 0.5, 0.0]])
    e = a * np.sin(w * t + np.arange(3))
    de = a * w * np.cos(w * t + np.arange(3))
    dde = -a * w * w * np.sin(w * t + np.arange(3))
    return e, de, dde


def reference_sigma(e):
    """The paper's two candidates written out directly."""
    out = np.empty_like(e)
    for i in range(len(e)):
        if np.isinf(KINF[i]):
            out[i] = K0[i] * e[i]
        else:
            out[i] = K0[i] * KINF[i] * e[i] / np.sqrt(KINF[i] ** 2 + K0[i] ** 2 * e[i] @ e[i])
    return out


def ours(f, *jet):
    """f applied row by row with each row's (k0, c)."""
    return np.array([f(*(tuple(x[i]) for x in jet), K0[i], C[i]) for i in range(len(jet[0]))])


def test_values_match_the_paper_formulas_and_bounds():
    e = np.random.default_rng(0).standard_normal((4, 3)) * 10
    s = ours(sigma, e)
    assert np.allclose(s, reference_sigma(e))
    assert np.allclose(bound(Sigma(K0, C)), KINF)
    norms = np.linalg.norm(s, axis=1)
    assert np.all(norms[:3] < KINF[:3])
    big = ours(sigma, 1e6 * e)
    assert np.allclose(np.linalg.norm(big[:3], axis=1), KINF[:3], rtol=1e-6)


@pytest.mark.parametrize("t", [0.0, 0.7, 2.3])
def test_time_derivatives_are_exact(t):
    h = 1e-5
    plus = reference_sigma(curve(t + h)[0])
    minus = reference_sigma(curve(t - h)[0])
    mid = reference_sigma(curve(t)[0])
    assert np.allclose(ours(sigma_rate, *curve(t)[:2]), (plus - minus) / (2 * h), atol=1e-8)
    assert np.allclose(
        ours(sigma_acceleration, *curve(t)), (plus - 2 * mid + minus) / h**2, atol=1e-4
    )


def test_jets_follow_leibniz():
    t = 0.4
    a = (np.sin(t), 2 * t, 0.5), (np.cos(t), 2.0, 0.0), (-np.sin(t), 0.0, 0.0)
    b = (t**3, 1.0, -t), (3 * t**2, 0.0, -1.0), (6 * t, 0.0, 0.0)
    d0, d1, d2 = jets.dot_jet(*a, *b)
    # d^2/dt^2 (t^3 sin t + 2 t - t/2) = 6 t sin t + 6 t^2 cos t - t^3 sin t
    assert np.isclose(d0, t**3 * np.sin(t) + 2 * t - 0.5 * t)
    assert np.isclose(d1, 3 * t**2 * np.sin(t) + t**3 * np.cos(t) + 2.0 - 0.5)
    assert np.isclose(d2, 6 * t * np.sin(t) + 6 * t**2 * np.cos(t) - t**3 * np.sin(t))
    v = (1.0, 2.0, 2.0), (0.5, -1.0, 0.0), (0.1, 0.2, 0.3)
    u0, u1, _u2, n0, n1, _n2 = jets.normalize(*v)
    assert np.isclose(n0, 3.0) and np.isclose(n1, (0.5 - 2.0) / 3.0)
    assert np.isclose(np.linalg.norm(u0), 1.0)
    assert np.isclose(np.dot(u0, u1), 0.0)  # d/dt |u|^2 = 0
    c = jets.cross_jet(*a, *b)
    h = 1e-5

    def at(s):  # a(s), b(s) from their Taylor jets (exact for these polynomial parts)
        return [np.array(x0) + s * np.array(x1) + 0.5 * s * s * np.array(x2) for x0, x1, x2 in
                (a, b)]  # fmt: skip

    fd = (np.cross(*at(h)) - np.cross(*at(-h))) / (2 * h)
    assert np.allclose(c[1], fd, atol=1e-8)
