"""Time jets: a signal together with its exact time derivatives.

A jet of order K is a tuple ``(x, x', x'', ..., x^(K))`` of arrays of equal shape. Products follow
Leibniz' rule, so every derivative the controller needs (eq. (18), (20) need the first and second
derivative of the virtual input) is computed exactly, never by finite differences.
"""

from __future__ import annotations

from collections.abc import Callable
from math import comb

import numpy as np
from numpy.typing import NDArray

from . import so3

Array = NDArray[np.float64]
Jet = tuple[Array, ...]


def product(a: Jet, b: Jet, op: Callable[[Array, Array], Array]) -> Jet:
    """(op(a, b))^(k) = sum_j C(k, j) op(a^(j), b^(k-j)) for a bilinear ``op``."""
    order = min(len(a), len(b))
    return tuple(sum(comb(k, j) * op(a[j], b[k - j]) for j in range(k + 1)) for k in range(order))


def matvec(m: Jet, v: Jet) -> Jet:
    """Jet of M v for matrices (..., 3, 3) and vectors (..., 3)."""
    return product(m, v, lambda x, y: np.einsum("...ij,...j->...i", x, y))


def matmul(a: Jet, b: Jet) -> Jet:
    return product(a, b, lambda x, y: x @ y)


def cross(a: Jet, b: Jet) -> Jet:
    return product(a, b, so3.cross)


def dot(a: Jet, b: Jet) -> Jet:
    return product(a, b, lambda x, y: np.sum(x * y, axis=-1))


def scale(s: Jet, v: Jet) -> Jet:
    """Jet of s v for a scalar signal s (...) and a vector signal v (..., 3)."""
    return product(s, v, lambda x, y: x[..., None] * y)


def transpose(m: Jet) -> Jet:
    return tuple(np.swapaxes(x, -1, -2) for x in m)


def constant(x: Array, order: int) -> Jet:
    x = np.asarray(x, dtype=float)
    return (x, *tuple(np.zeros_like(x) for _ in range(order)))


def norm(v: Jet) -> Jet:
    """Jet (order <= 2) of the Euclidean norm |v| (v != 0)."""
    n = np.linalg.norm(v[0], axis=-1)
    out = [n]
    if len(v) > 1:
        dn = np.sum(v[0] * v[1], axis=-1) / n
        out.append(dn)
    if len(v) > 2:
        out.append((np.sum(v[1] * v[1], axis=-1) + np.sum(v[0] * v[2], axis=-1) - dn * dn) / n)
    if len(v) > 3:
        raise ValueError("norm jets are implemented up to order 2")
    return tuple(out)


def reciprocal(s: Jet) -> Jet:
    """Jet (order <= 2) of 1/s for a non-zero scalar signal."""
    r = 1.0 / s[0]
    out = [r]
    if len(s) > 1:
        out.append(-s[1] * r * r)
    if len(s) > 2:
        out.append(-s[2] * r * r + 2.0 * s[1] * s[1] * r**3)
    if len(s) > 3:
        raise ValueError("reciprocal jets are implemented up to order 2")
    return tuple(out)


def normalize(v: Jet) -> tuple[Jet, Jet]:
    """(v/|v|, |v|) as jets of order <= 2."""
    n = norm(v)
    return scale(reciprocal(n), v), n
