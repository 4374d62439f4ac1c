"""3-vectors and 3x3 matrices as tuples, so that the compiled maths keeps them in registers.

A vector is ``(x, y, z)``, a matrix a tuple of its three rows. Arrays hold the per-UAV data;
``vector(a, i)`` reads row i of an (n, 3) array and ``store_vector(a, i, v)`` writes it.
"""

from __future__ import annotations

import math

from .compiler import jit

E3 = (0.0, 0.0, 1.0)  # points down (NED)
IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@jit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@jit
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@jit
def neg(a):
    return (-a[0], -a[1], -a[2])


@jit
def scale(s, a):
    """s a for a scalar s."""
    return (s * a[0], s * a[1], s * a[2])


@jit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jit
def mat_vec(m, v):
    """M v."""
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


@jit
def mat_t_vec(m, v):
    """M^T v."""
    return add(add(scale(v[0], m[0]), scale(v[1], m[1])), scale(v[2], m[2]))


@jit
def transpose(m):
    return (
        (m[0][0], m[1][0], m[2][0]),
        (m[0][1], m[1][1], m[2][1]),
        (m[0][2], m[1][2], m[2][2]),
    )


@jit
def mat_mul(a, b):
    """A B."""
    return (mat_t_vec(b, a[0]), mat_t_vec(b, a[1]), mat_t_vec(b, a[2]))


@jit
def mat_add(a, b):
    return (add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2]))


@jit
def mat_scale(s, a):
    return (scale(s, a[0]), scale(s, a[1]), scale(s, a[2]))


@jit
def third_column(m):
    """M e3."""
    return (m[0][2], m[1][2], m[2][2])


@jit
def hat(a):
    """S(a) of eq. (2): S(a) b = a x b."""
    return ((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0))


@jit
def vee(m):
    """The inverse of hat, on the skew-symmetric part of m."""
    return (
        0.5 * (m[2][1] - m[1][2]),
        0.5 * (m[0][2] - m[2][0]),
        0.5 * (m[1][0] - m[0][1]),
    )


@jit
def columns(x, y, z):
    """The matrix [x y z] with the given columns."""
    return transpose((x, y, z))


@jit
def exp_so3(theta):
    """exp(S(theta)) by Rodrigues' formula, with Taylor series for small angles."""
    angle2 = dot(theta, theta)
    if angle2 < 1e-8:
        a = 1.0 - angle2 / 6.0 + angle2**2 / 120.0
        b = 0.5 - angle2 / 24.0 + angle2**2 / 720.0
    else:
        angle = math.sqrt(angle2)
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / angle2
    k = hat(theta)
    return mat_add(IDENTITY, mat_add(mat_scale(a, k), mat_scale(b, mat_mul(k, k))))


# ---- rows of arrays ------------------------------------------------------------------------------
@jit
def vector(a, i):
    """Row i of an (n, 3) array."""
    return (a[i, 0], a[i, 1], a[i, 2])


@jit
def matrix(a, i):
    """Matrix i of an (n, 3, 3) array."""
    return (
        (a[i, 0, 0], a[i, 0, 1], a[i, 0, 2]),
        (a[i, 1, 0], a[i, 1, 1], a[i, 1, 2]),
        (a[i, 2, 0], a[i, 2, 1], a[i, 2, 2]),
    )


@jit
def store_vector(a, i, v):
    a[i, 0], a[i, 1], a[i, 2] = v[0], v[1], v[2]


@jit
def store_matrix(a, i, m):
    for r in range(3):
        a[i, r, 0], a[i, r, 1], a[i, r, 2] = m[r][0], m[r][1], m[r][2]


@jit
def copy_into(dst, src) -> None:
    """dst[...] = src for two arrays of one shape. numba compiles its broadcasting assignment
    with an error path that formats the shapes, once per pair of ranks (about half a second of
    a first start each); this loop has neither, and one check of the sizes (numba does not
    check indices)."""
    if dst.size != src.size:
        raise ValueError("copy_into: the arrays differ in size")
    for k in range(src.size):
        dst.flat[k] = src.flat[k]
