"""SO(3) primitives against independent computations (scipy's expm, explicit formulas)."""

import numpy as np
import pytest
from scipy.linalg import expm

from formation_playground.maths import so3, vec3
from formation_playground.maths.dop853 import project
from support import rows, skew

RNG = np.random.default_rng(0)


def test_hat_is_cross_product_and_vee_inverts_it():
    a, b = RNG.standard_normal((2, 50, 3))
    assert np.allclose(rows(lambda x, y: vec3.mat_vec(vec3.hat(x), y), a, b), np.cross(a, b))
    assert np.allclose(vec3.hat(tuple(a[0])), skew(a[0]))
    assert np.allclose(rows(lambda x: vec3.vee(vec3.hat(x)), a), a)
    assert np.allclose(rows(vec3.cross, a, b), np.cross(a, b))


def test_matrix_helpers_match_numpy():
    m, n = RNG.standard_normal((2, 3, 3))
    v = RNG.standard_normal(3)
    tm, tn, tv = tuple(map(tuple, m)), tuple(map(tuple, n)), tuple(v)
    assert np.allclose(vec3.mat_mul(tm, tn), m @ n, atol=1e-15)
    assert np.allclose(vec3.mat_t_vec(tm, tv), m.T @ v, atol=1e-15)
    assert np.allclose(vec3.transpose(tm), m.T)
    assert np.allclose(vec3.columns(*tm), m.T)


@pytest.mark.parametrize("scale", [1e-9, 1e-5, 1e-3, 0.5, 3.0, np.pi - 1e-6])
def test_exp_matches_matrix_exponential(scale):
    axis = RNG.standard_normal((20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    for t in scale * axis:
        assert np.allclose(vec3.exp_so3(tuple(t)), expm(skew(t)), atol=1e-14, rtol=0)


def test_project_returns_the_polar_factor():
    """dop853.project against the SVD polar factor U V^T (the nearest rotation)."""
    r = so3.random_rotations(10, RNG)
    noisy = r + 1e-4 * RNG.standard_normal(r.shape)
    u, _, vt = np.linalg.svd(noisy)
    p = noisy.copy()
    drift = project(p)
    assert drift == pytest.approx(so3.orthogonality_error(noisy).max())
    assert np.allclose(p, u @ vt, atol=1e-14)
    assert np.all(so3.orthogonality_error(p) < 1e-14)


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


def test_copy_into_copies_any_layout_and_refuses_another_size():
    """vec3.copy_into, numba's ``dst[...] = src`` without its compiled shape formatting:
    element by element in C order, from a strided view too; a size mismatch is an error
    (numba checks no index, so a short destination would be written past its end)."""
    src = np.arange(24.0).reshape(2, 3, 4)
    dst = np.zeros((2, 3, 4))
    vec3.copy_into(dst, src)
    assert np.array_equal(dst, src)
    column = np.zeros(3)
    vec3.copy_into(column, src[1, :, 2])  # a strided view
    assert np.array_equal(column, [14.0, 18.0, 22.0])
    with pytest.raises(ValueError, match="differ in size"):
        vec3.copy_into(np.zeros(5), np.zeros(6))
