"""sigma functions: values, bounds and exact time derivatives against finite differences."""

import numpy as np
import pytest

from formation_playground import jets
from formation_playground.saturation import bound, coefficient, potential, sigma_jet

K0 = np.array([1.0, 0.5, 3.0, 2.0])
KINF = np.array([1.0, 2.0, 0.7, np.inf])  # the last one is the linear sigma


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


def test_values_match_the_paper_formulas_and_bounds():
    e = np.random.default_rng(0).standard_normal((4, 3)) * 10
    s = sigma_jet((e,), K0, coefficient(K0, KINF))[0]
    assert np.allclose(s, reference_sigma(e))
    norms = np.linalg.norm(s, axis=1)
    assert np.all(norms[:3] < bound(KINF)[:3])
    big = sigma_jet((1e6 * e,), K0, coefficient(K0, KINF))[0]
    assert np.allclose(np.linalg.norm(big[:3], axis=1), KINF[:3], rtol=1e-6)


@pytest.mark.parametrize("t", [0.0, 0.7, 2.3])
def test_time_derivatives_are_exact(t):
    c = coefficient(K0, KINF)
    s = sigma_jet(curve(t), K0, c)
    h = 1e-5
    plus = reference_sigma(curve(t + h)[0])
    minus = reference_sigma(curve(t - h)[0])
    mid = reference_sigma(curve(t)[0])
    assert np.allclose(s[1], (plus - minus) / (2 * h), atol=1e-8)
    assert np.allclose(s[2], (plus - 2 * mid + minus) / h**2, atol=1e-4)


def test_potential_gradient_is_sigma():
    """V_sigma(e) = 1/2 int_0^{e^T e} s: its gradient is sigma(e) (section 2)."""
    c = coefficient(K0, KINF)
    e = np.random.default_rng(3).standard_normal((4, 3))
    h = 1e-6
    grad = np.empty_like(e)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        grad[:, k] = (potential(e + d, K0, c) - potential(e - d, K0, c)) / (2 * h)
    assert np.allclose(grad, reference_sigma(e), atol=1e-8)
    assert np.all(potential(np.zeros((4, 3)), K0, c) == 0)


def test_jet_products_follow_leibniz():
    t = 0.4
    a = (np.array([np.sin(t)]), np.array([np.cos(t)]), np.array([-np.sin(t)]))
    b = (np.array([t**3]), np.array([3 * t**2]), np.array([6 * t]))
    p = jets.product(a, b, lambda x, y: x * y)
    # d^2/dt^2 (t^3 sin t) = 6 t sin t + 6 t^2 cos t - t^3 sin t
    assert np.isclose(p[2][0], 6 * t * np.sin(t) + 6 * t**2 * np.cos(t) - t**3 * np.sin(t))
    v = (np.array([[1.0, 2.0, 2.0]]), np.array([[0.5, -1.0, 0.0]]), np.array([[0.1, 0.2, 0.3]]))
    u, n = jets.normalize(v)
    assert np.isclose(n[0][0], 3.0)
    assert np.allclose(np.linalg.norm(u[0], axis=-1), 1.0)
    assert np.allclose(np.sum(u[0] * u[1], -1), 0.0)  # d/dt |u|^2 = 0
