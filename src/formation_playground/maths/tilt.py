"""The minimal-tilt rotation of eq. (17b), its body rate (18) and the rate's derivative.

For a unit vector f with f_3 > -1, R(f) is the rotation about e3 x f that takes e3 to f
(R(f) e3 = f). The controller uses it for R_d,i (the desired thrust direction relative to the
reference attitude); the paper's reference heading ("tilt") uses it for R_r,i.
"""

from __future__ import annotations

from .compiler import jit


@jit
def rotation(f):
    """R(f) of (17b)."""
    f1, f2, f3 = f
    c = 1.0 + f3
    return (
        (1.0 - f1 * f1 / c, -f1 * f2 / c, f1),
        (-f1 * f2 / c, 1.0 - f2 * f2 / c, f2),
        (-f1, -f2, f3),
    )


@jit
def body_rate(f, df):
    """omega_d of (18): R(f)^T dR(f)/dt = S(omega_d)."""
    f1, f2, f3 = f
    d1, d2, d3 = df
    c = 1.0 + f3
    return (-d2 + f2 * d3 / c, d1 - f1 * d3 / c, (f2 * d1 - f1 * d2) / c)


@jit
def body_rate_derivative(f, df, ddf):
    """d omega_d/dt: (18) differentiated once more (the f1' f2' - f2' f1' terms cancel)."""
    f1, f2, f3 = f
    d1, d2, d3 = df
    a1, a2, a3 = ddf
    c = 1.0 + f3
    c2 = c * c
    return (
        -a2 + (d2 * d3 + f2 * a3) / c - f2 * d3 * d3 / c2,
        a1 - (d1 * d3 + f1 * a3) / c + f1 * d3 * d3 / c2,
        (f2 * a1 - f1 * a2) / c - (f2 * d1 - f1 * d2) * d3 / c2,
    )
