"""Eq. (17b) and (18): R_d is a rotation taking e3 to f_d, and R_d^T R_d' = S(omega_d)."""

import numpy as np

from formation_playground.maths import tilt
from formation_playground.maths.so3 import orthogonality_error
from support import rows, vee


def direction(t):
    """A smooth unit-vector curve with f_3 > 0, as a function of t, written out explicitly."""
    v = np.array(
        [
            [0.6 * np.sin(1.3 * t), 0.4 * np.cos(0.7 * t), 1.0 + 0.2 * np.sin(t)],
            [-0.9 * np.cos(2.0 * t), 0.8 * np.sin(0.5 * t + 1), 0.3 + 0.1 * t * t],
        ]
    )
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def jet(t, h=1e-4):
    """f, f', f'' of direction(t) by high-order central differences (test side only)."""
    f = [direction(t + k * h) for k in (-2, -1, 0, 1, 2)]
    d1 = (f[0] - 8 * f[1] + 8 * f[3] - f[4]) / (12 * h)
    d2 = (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h * h)
    return f[2], d1, d2


def rotation(f):
    return rows(tilt.rotation, f)


def body_rate(f, df):
    return rows(tilt.body_rate, f, df)


def test_rotation_takes_e3_to_f_and_is_minimal_tilt():
    f = direction(0.3)
    r = rotation(f)
    assert np.all(orthogonality_error(r) < 1e-14)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[:, :, 2], f)
    # minimal tilt: the rotation axis is e3 x f, so it leaves e3 x f fixed
    axis = np.cross([0.0, 0.0, 1.0], f)
    assert np.allclose(np.einsum("nij,nj->ni", r, axis), axis)


def test_body_rate_18_matches_finite_difference_of_R_d():
    for t in (0.0, 0.8, 2.1):
        f, df, _ddf = jet(t)
        h = 1e-5
        dr = (rotation(direction(t + h)) - rotation(direction(t - h))) / (2 * h)
        fd_omega = vee(np.swapaxes(rotation(f), 1, 2) @ dr)
        assert np.allclose(body_rate(f, df), fd_omega, atol=1e-8)


def test_body_rate_derivative_matches_finite_difference_of_omega_d():
    for t in (0.2, 1.5):
        h = 1e-4
        plus, minus = jet(t + h), jet(t - h)
        fd = (body_rate(*plus[:2]) - body_rate(*minus[:2])) / (2 * h)
        assert np.allclose(rows(tilt.body_rate_derivative, *jet(t)), fd, atol=1e-6)
