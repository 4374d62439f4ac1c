"""The functions sigma(e) = s(e^T e) e of section 2, with exact first and second time derivatives.

One family covers both candidates the paper names:

    s(q) = k0 / sqrt(1 + c q),   c = (k0 / kinf)^2

gives the bounded sigma(e) = k0 kinf e / sqrt(kinf^2 + k0^2 e^T e) (|sigma| < kinf), and
``kinf = inf`` (c = 0) gives the linear sigma(e) = k0 e. Parameters are arrays, one entry per row
of ``e``, so every UAV and every edge can have its own function.
"""

from __future__ import annotations

import numpy as np

from .jets import Array, Jet


def coefficient(k0: Array, kinf: Array) -> Array:
    """c = (k0/kinf)^2; 0 for the linear function (kinf = inf)."""
    return (np.asarray(k0, dtype=float) / np.asarray(kinf, dtype=float)) ** 2


def bound(kinf: Array) -> Array:
    """M_sigma = sup |sigma(e)| (Definition 2): kinf, infinite for the linear function."""
    return np.asarray(kinf, dtype=float)


def sigma_jet(e: Jet, k0: Array, c: Array) -> Jet:
    """Jet of sigma(e) for a jet of e with rows (m, 3); k0 and c are (m,).

    With q = e^T e (notes):
        sigma'  = s e' + s' q' e
        sigma'' = s e'' + 2 s' q' e' + (s'' q'^2 + s' q'') e
        q' = 2 e^T e',  q'' = 2 (e'^T e' + e^T e'').
    """
    q = np.sum(e[0] * e[0], axis=-1)
    base = 1.0 / np.sqrt(1.0 + c * q)  # (1 + c q)^(-1/2)
    s = k0 * base
    out = [s[:, None] * e[0]]
    if len(e) > 1:
        ds = -0.5 * k0 * c * base**3  # s'(q)
        dq = 2.0 * np.sum(e[0] * e[1], axis=-1)
        out.append(s[:, None] * e[1] + (ds * dq)[:, None] * e[0])
    if len(e) > 2:
        dds = 0.75 * k0 * c * c * base**5  # s''(q)
        ddq = 2.0 * (np.sum(e[1] * e[1], axis=-1) + np.sum(e[0] * e[2], axis=-1))
        out.append(
            s[:, None] * e[2]
            + (2.0 * ds * dq)[:, None] * e[1]
            + (dds * dq * dq + ds * ddq)[:, None] * e[0]
        )
    if len(e) > 3:
        raise ValueError("sigma jets are implemented up to order 2")
    return tuple(out)


def potential(e: Array, k0: Array, c: Array) -> Array:
    """V_sigma(e) = 1/2 int_0^{e^T e} s(x) dx (section 2), used by Lyapunov checks."""
    q = np.sum(e * e, axis=-1)
    c = np.asarray(c, dtype=float)
    safe = np.where(c > 0, c, 1.0)
    bounded = k0 * (np.sqrt(1.0 + safe * q) - 1.0) / safe
    return np.where(c > 0, bounded, 0.5 * k0 * q)
