"""Rigid-body dynamics (5) of n different quadrotors, written with the inertial velocity.

With rho' = R nu, (5b) becomes rho'' = g e3 - (f/m) R e3 in the NED inertial frame (e3 points
down). The attitude moves as R' = R S(omega) (5c) and J omega' = S(J omega) omega + tau (5d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .jets import Array
from .so3 import E3, cross
from .state import Plant, State


@dataclass(frozen=True)
class StateRate:
    """Time derivative of a State; ``body_rate`` is omega, the rate of R in R' = R S(omega)."""

    velocity: Array  # rho'
    acceleration: Array  # rho''
    body_rate: Array  # omega
    angular_acceleration: Array  # omega'


def rate(state: State, thrust: Array, torque: Array, plant: Plant) -> StateRate:
    r, omega = state.attitude, state.angular_velocity
    accel = plant.gravity * E3 - (thrust / plant.mass)[:, None] * r[:, :, 2]  # (5b)
    j_omega = np.einsum("nij,nj->ni", plant.inertia, omega)
    domega = np.linalg.solve(plant.inertia, (cross(j_omega, omega) + torque)[..., None])[..., 0]
    return StateRate(state.velocity, accel, omega, domega)  # (5d): S(J w) w = (J w) x w
