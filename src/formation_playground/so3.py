"""Rotations on SO(3): the hat map S(.) of eq. (2), its inverse, the exponential map and helpers.

Every function is vectorised over leading axes: vectors are ``(..., 3)``, matrices ``(..., 3, 3)``.
No Euler angles and no quaternions are used anywhere in the core.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

E1 = np.array([1.0, 0.0, 0.0])
E2 = np.array([0.0, 1.0, 0.0])
E3 = np.array([0.0, 0.0, 1.0])


def cross(a: Array, b: Array) -> Array:
    """a x b over the last axis, broadcasting; much cheaper than np.cross for small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def hat(a: Array) -> Array:
    """S(a) of eq. (2): the skew matrix with S(a) b = a x b."""
    a = np.asarray(a, dtype=float)
    out = np.zeros((*a.shape[:-1], 3, 3))
    out[..., 0, 1] = -a[..., 2]
    out[..., 0, 2] = a[..., 1]
    out[..., 1, 0] = a[..., 2]
    out[..., 1, 2] = -a[..., 0]
    out[..., 2, 0] = -a[..., 1]
    out[..., 2, 1] = a[..., 0]
    return out


def vee(m: Array) -> Array:
    """Inverse of :func:`hat`, applied to the skew-symmetric part of ``m``."""
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def angle(r: Array) -> Array:
    """The rotation angle in [0, pi] of rotation matrices (..., 3, 3), in radians.

    atan2(sin, cos) with sin = |vee(R)| and cos = (tr R - 1) / 2: exact to rounding at every
    angle, where arccos((tr R - 1) / 2) alone loses half the digits near 0 and near pi.
    """
    cos = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)
    sin = np.linalg.norm(vee(r), axis=-1)
    return np.arctan2(sin, cos)


def exp(theta: Array) -> Array:
    """exp(S(theta)) by Rodrigues' formula, with Taylor series for small angles."""
    theta = np.asarray(theta, dtype=float)
    angle2 = np.sum(theta * theta, axis=-1)[..., None, None]
    angle = np.sqrt(angle2)
    small = angle2 < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle2 / 6.0 + angle2**2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle2 / 24.0 + angle2**2 / 720.0, (1.0 - np.cos(safe)) / safe**2)
    k = hat(theta)
    return np.eye(3) + a * k + b * (k @ k)


def project(m: Array) -> Array:
    """The nearest rotation to ``m`` in the Frobenius norm (polar decomposition via SVD)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


def orthogonality_error(m: Array) -> Array:
    """max |R^T R - I| per matrix: how far ``m`` has drifted off SO(3)."""
    err = np.swapaxes(m, -1, -2) @ m - np.eye(3)
    return np.max(np.abs(err), axis=(-2, -1))


def is_rotation(m: Array, tol: float = 1e-6) -> bool:
    m = np.asarray(m, dtype=float)
    return bool(
        m.shape[-2:] == (3, 3)
        and np.all(orthogonality_error(m) < tol)
        and np.all(np.linalg.det(m) > 0)
    )


def random_rotations(n: int, rng: np.random.Generator) -> Array:
    """n rotations drawn uniformly (Haar measure) on SO(3).

    Uses the QR decomposition of a Gaussian matrix with the sign fix of Mezzadri (2007),
    which gives the Haar distribution on O(3); a column flip then maps it onto SO(3).
    """
    z = rng.standard_normal((n, 3, 3))
    q, r = np.linalg.qr(z)
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]
    flip = np.linalg.det(q) < 0
    q[flip, :, 0] *= -1.0
    return q


def rot_x(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> Array:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
