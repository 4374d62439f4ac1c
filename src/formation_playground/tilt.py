"""The minimal-tilt rotation of eq. (17b) and its body rate, eq. (18), with the rate's derivative.

For a unit vector f with f_3 > -1, R(f) is the rotation about e3 x f that takes e3 to f
(R(f) e3 = f). The controller uses it for R_d,i (the desired thrust direction relative to the
reference attitude); the paper's reference heading ("tilt") uses it for R_r,i.
"""

from __future__ import annotations

import numpy as np

from .jets import Array


def rotation(f: Array) -> Array:
    """R_d of eq. (17b) for unit vectors f (n, 3) with f_3 > -1."""
    f1, f2, f3 = f[:, 0], f[:, 1], f[:, 2]
    c = 1.0 + f3
    r = np.empty((len(f), 3, 3))
    r[:, 0, 0] = 1.0 - f1 * f1 / c
    r[:, 0, 1] = -f1 * f2 / c
    r[:, 0, 2] = f1
    r[:, 1, 0] = -f1 * f2 / c
    r[:, 1, 1] = 1.0 - f2 * f2 / c
    r[:, 1, 2] = f2
    r[:, 2, 0] = -f1
    r[:, 2, 1] = -f2
    r[:, 2, 2] = f3
    return r


def body_rate(f: Array, df: Array) -> Array:
    """omega_d of eq. (18): R(f)^T dR(f)/dt = S(omega_d)."""
    f1, f2, f3 = f[:, 0], f[:, 1], f[:, 2]
    d1, d2, d3 = df[:, 0], df[:, 1], df[:, 2]
    c = 1.0 + f3
    return np.stack([-d2 + f2 * d3 / c, d1 - f1 * d3 / c, (f2 * d1 - f1 * d2) / c], axis=-1)


def body_rate_derivative(f: Array, df: Array, ddf: Array) -> Array:
    """d omega_d/dt: eq. (18) differentiated once more (the f1' f2' - f2' f1' terms cancel)."""
    f1, f2, f3 = f[:, 0], f[:, 1], f[:, 2]
    d1, d2, d3 = df[:, 0], df[:, 1], df[:, 2]
    a1, a2, a3 = ddf[:, 0], ddf[:, 1], ddf[:, 2]
    c = 1.0 + f3
    c2 = c * c
    return np.stack(
        [
            -a2 + (d2 * d3 + f2 * a3) / c - f2 * d3 * d3 / c2,
            a1 - (d1 * d3 + f1 * a3) / c + f1 * d3 * d3 / c2,
            (f2 * a1 - f1 * a2) / c - (f2 * d1 - f1 * d2) * d3 / c2,
        ],
        axis=-1,
    )
