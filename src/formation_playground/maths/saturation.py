"""The functions sigma(e) = s(e^T e) e of section 2, with exact first and second time derivatives.

One family covers both candidates the paper names:

    s(q) = k0 / sqrt(1 + c q),   c = (k0 / kinf)^2

gives the bounded sigma(e) = k0 kinf e / sqrt(kinf^2 + k0^2 e^T e) (|sigma| < kinf), and
``kinf = inf`` (c = 0) gives the linear sigma(e) = k0 e. Every UAV and every edge has its own
(k0, c). With q = e^T e (notes):

    sigma'  = s e' + s' q' e,                           q'  = 2 e^T e'
    sigma'' = s e'' + 2 s' q' e' + (s'' q'^2 + s' q'') e,  q'' = 2 (e'^T e' + e^T e'')
"""

from __future__ import annotations

import math

import numpy as np

from .compiler import jit
from .jets import Array
from .model import Sigma
from .vec3 import add, dot, scale


def coefficient(k0: Array, kinf: Array) -> Array:
    """c = (k0/kinf)^2; 0 for the linear function (kinf = inf)."""
    return (np.asarray(k0, dtype=float) / np.asarray(kinf, dtype=float)) ** 2


def bound(s: Sigma) -> Array:
    """M_sigma = sup |sigma(e)| = k0 / sqrt(c) (Definition 2): kinf; infinite for the linear one."""
    with np.errstate(divide="ignore"):
        return np.where(s.c > 0, s.k0 / np.sqrt(np.where(s.c > 0, s.c, 1.0)), np.inf)


@jit
def sigma(e, k0, c):
    return scale(k0 / math.sqrt(1.0 + c * dot(e, e)), e)


@jit
def sigma_rate(e, de, k0, c):
    """sigma' = s e' + s'(q) q' e."""
    base = 1.0 / math.sqrt(1.0 + c * dot(e, e))  # (1 + c q)^(-1/2)
    s = k0 * base
    ds = -0.5 * k0 * c * base**3  # s'(q)
    dq = 2.0 * dot(e, de)
    return add(scale(s, de), scale(ds * dq, e))


@jit
def sigma_acceleration(e, de, dde, k0, c):
    """sigma'' = s e'' + 2 s' q' e' + (s'' q'^2 + s' q'') e."""
    base = 1.0 / math.sqrt(1.0 + c * dot(e, e))
    s = k0 * base
    ds = -0.5 * k0 * c * base**3
    dds = 0.75 * k0 * c * c * base**5  # s''(q)
    dq = 2.0 * dot(e, de)
    ddq = 2.0 * (dot(de, de) + dot(e, dde))
    return add(add(scale(s, dde), scale(2.0 * ds * dq, de)), scale(dds * dq * dq + ds * ddq, e))
