"""SO(3) primitives against independent computations (scipy's expm, explicit formulas)."""

import numpy as np
import pytest
from scipy.linalg import expm

from formation_playground import so3
from support import skew

RNG = np.random.default_rng(0)


def test_hat_is_cross_product_and_vee_inverts_it():
    a, b = RNG.standard_normal((2, 50, 3))
    assert np.allclose(np.einsum("nij,nj->ni", so3.hat(a), b), np.cross(a, b))
    assert np.allclose(so3.hat(a[0]), skew(a[0]))
    assert np.allclose(so3.vee(so3.hat(a)), a)
    assert np.allclose(so3.cross(a, b), np.cross(a, b))


@pytest.mark.parametrize("scale", [1e-9, 1e-5, 1e-3, 0.5, 3.0, np.pi - 1e-6])
def test_exp_matches_matrix_exponential(scale):
    axis = RNG.standard_normal((20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    theta = scale * axis
    ours = so3.exp(theta)
    for t, r in zip(theta, ours, strict=True):
        assert np.allclose(r, expm(skew(t)), atol=1e-14, rtol=0)


def test_project_returns_the_nearest_rotation():
    r = so3.random_rotations(10, RNG)
    noisy = r + 1e-4 * RNG.standard_normal(r.shape)
    p = so3.project(noisy)
    assert np.all(so3.orthogonality_error(p) < 1e-14)
    assert np.all(np.linalg.det(p) > 0)
    assert np.abs(p - r).max() < 1e-3


def test_random_rotations_are_haar_uniform():
    """Under the Haar measure, the rotation angle has density (1 - cos a)/pi on [0, pi]:
    E[cos a] = -1/2, and E[R] = 0."""
    r = so3.random_rotations(40000, np.random.default_rng(1))
    assert np.all(so3.orthogonality_error(r) < 1e-12)
    assert np.all(np.linalg.det(r) > 0)
    cos_angle = (np.trace(r, axis1=1, axis2=2) - 1) / 2
    assert abs(cos_angle.mean() + 0.5) < 0.01
    assert np.abs(r.mean(axis=0)).max() < 0.01
    # upside-down attitudes (body z pointing up) are drawn as often as right-way-up ones
    assert abs(np.mean(r[:, 2, 2] < 0) - 0.5) < 0.01


@pytest.mark.parametrize("scale", [1e-9, 1e-5, 0.5, 2.0, np.pi - 1e-7, np.pi])
def test_angle_of_a_rotation_is_the_length_of_its_axis_angle(scale):
    axis = RNG.standard_normal((20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    rotations = np.stack([expm(skew(scale * a)) for a in axis])  # scipy, not so3.exp
    assert np.allclose(so3.angle(rotations), scale, rtol=1e-9, atol=1e-15)
