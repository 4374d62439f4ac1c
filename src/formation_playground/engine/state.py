"""The simulated state and the fixed per-UAV physical parameters, as plain typed arrays."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..maths.jets import Array


@dataclass(frozen=True)
class State:
    """The state of all n UAVs at time t (rows are UAVs).

    ``velocity`` is inertial, rho' = R nu (5a); ``angular_velocity`` is the body rate omega.
    """

    t: float
    position: Array  # rho (n, 3), NED
    velocity: Array  # rho' (n, 3)
    attitude: Array  # R (n, 3, 3), body to inertial
    angular_velocity: Array  # omega (n, 3), body

    @property
    def n(self) -> int:
        return len(self.position)

    def replace(self, **changes: object) -> State:
        return replace(self, **changes)

    def is_finite(self) -> bool:
        return bool(
            np.isfinite(self.position).all()
            and np.isfinite(self.velocity).all()
            and np.isfinite(self.attitude).all()
            and np.isfinite(self.angular_velocity).all()
        )
