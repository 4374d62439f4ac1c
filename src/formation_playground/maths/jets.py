"""Jets of order 2: a signal with its exact first and second time derivatives, (x, x', x'').

Products follow Leibniz' rule, so every derivative the references and the controller need is
exact, never a finite difference. (``Array`` is the package's array type.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .compiler import jit
from .vec3 import add, cross, dot, scale

Array = NDArray[np.float64]


@jit
def normalize(v0, v1, v2):
    """(v/|v|, |v|) with derivatives 0..2: u0, u1, u2, n0, n1, n2."""
    n0 = math.sqrt(dot(v0, v0))
    n1 = dot(v0, v1) / n0
    n2 = (dot(v1, v1) + dot(v0, v2) - n1 * n1) / n0
    r0 = 1.0 / n0
    r1 = -n1 * r0 * r0
    r2 = -n2 * r0 * r0 + 2.0 * n1 * n1 * r0**3
    u0 = scale(r0, v0)
    u1 = add(scale(r0, v1), scale(r1, v0))
    u2 = add(add(scale(r0, v2), scale(2.0 * r1, v1)), scale(r2, v0))
    return u0, u1, u2, n0, n1, n2


@jit
def cross_jet(a0, a1, a2, b0, b1, b2):
    """The jet of a x b."""
    return (
        cross(a0, b0),
        add(cross(a0, b1), cross(a1, b0)),
        add(add(cross(a0, b2), scale(2.0, cross(a1, b1))), cross(a2, b0)),
    )


@jit
def dot_jet(a0, a1, a2, b0, b1, b2):
    """The jet of a . b."""
    return dot(a0, b0), dot(a0, b1) + dot(a1, b0), dot(a0, b2) + 2.0 * dot(a1, b1) + dot(a2, b0)


@jit
def scale_jet(s0, s1, s2, v0, v1, v2):
    """The jet of s v for a scalar signal s."""
    return (
        scale(s0, v0),
        add(scale(s0, v1), scale(s1, v0)),
        add(add(scale(s0, v2), scale(2.0 * s1, v1)), scale(s2, v0)),
    )
