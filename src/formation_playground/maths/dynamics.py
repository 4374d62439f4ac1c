"""Rigid-body dynamics (5) of n different quadrotors, written with the inertial velocity.

With rho' = R nu, (5b) becomes rho'' = g e3 - (f/m) R e3 in the NED inertial frame (e3 points
down). The attitude moves as R' = R S(omega) (5c) and J omega' = S(J omega) omega + tau (5d),
where S(J omega) omega = (J omega) x omega.
"""

from __future__ import annotations

from .compiler import jit
from .vec3 import E3, add, cross, mat_vec, scale, sub, third_column


@jit
def acceleration(gravity, m, f, r):
    """(5b): rho'' = g e3 - (f/m) R e3."""
    return sub(scale(gravity, E3), scale(f / m, third_column(r)))


@jit
def angular_acceleration(j, j_inv, omega, tau):
    """(5d): omega' = J^-1 ((J omega) x omega + tau)."""
    return mat_vec(j_inv, add(cross(mat_vec(j, omega), omega), tau))
