"""Checks on SO(3) and random rotations, vectorised over leading axes (matrices ``(..., 3, 3)``).

The maths of the closed loop works on tuples (vec3.py: hat, vee, exp). No Euler angles and no
quaternions are used anywhere in the core.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def angle(r: Array) -> Array:
    """The rotation angle in [0, pi] of rotation matrices (..., 3, 3), in radians.

    atan2(sin, cos) with sin = |vee(R)| (the axial vector of R's skew part) and
    cos = (tr R - 1) / 2: exact to rounding at every angle, where arccos((tr R - 1) / 2) alone
    loses half the digits near 0 and near pi.
    """
    cos = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)
    axial = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        axis=-1,
    )
    return np.arctan2(0.5 * np.linalg.norm(axial, axis=-1), cos)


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
