"""Feasible reference trajectories (6) by differential flatness.

Each UAV's reference position is rho_r,i = rho_f + R_f s(t) p_r,i (section 3.2). Its thrust and
attitude follow from (6b) written in the inertial frame, f_r R_r e3 = m (g e3 - rho_r''):

- f_r = m |g e3 - rho_r''|, and the body z axis z_r = R_r e3 is its direction;
- the heading fixes the rest of R_r:
  * ``tilt``: the minimal tilt from e3 (eq. (17b)), the paper's choice; singular upside down;
  * ``pin``: a body axis (x or y) is kept as close as possible to a direction fixed in the
    formation frame; smooth through inverted flight (loops), singular only when that direction
    is parallel to the thrust;
- omega_r needs the jerk, d omega_r/dt the snap of rho_r; all derivatives are exact jets.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb
from typing import Literal

import numpy as np

from . import jets, tilt
from .formation import FrameJet, FrameMotion, ShapeScale
from .jets import Array
from .so3 import E3, vee


@dataclass(frozen=True)
class Heading:
    kind: Literal["tilt", "pin"] = "tilt"
    body_axis: Literal["x", "y"] = "x"
    direction: Array = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))  # in frame F


@dataclass(frozen=True)
class Reference:
    """Reference state and input (6) of every UAV at one instant; rows are UAVs."""

    position: Array  # rho_r (n, 3)
    velocity: Array  # d rho_r/dt = R_r nu_r, inertial (n, 3)
    acceleration: Array  # (n, 3)
    attitude: Array  # R_r (n, 3, 3)
    angular_velocity: Array  # omega_r, body (n, 3)
    angular_acceleration: Array  # d omega_r/dt (n, 3)
    thrust: Array  # f_r (n,)
    thrust_rate: Array  # d f_r/dt (n,)
    thrust_acceleration: Array  # d^2 f_r/dt^2 (n,)
    heading_clearance: Array  # how far from the heading rule's singularity, in [0, 1] (n,)


@dataclass(frozen=True)
class ReferenceModel:
    """Everything that defines the references: the frame motion, shape, heading and masses."""

    motion: FrameMotion
    shape: Array  # p_r,i in the formation frame (n, 3)
    scale: ShapeScale
    heading: Heading
    mass: Array  # (n,)
    gravity: float

    def frame(self, t: float) -> FrameJet:
        return self.motion.at(t)

    def positions(self, frame: FrameJet, t: float) -> jets.Jet:
        """rho_r and its derivatives 0..4: rho_f^(k) + sum_j C(k,j) R_f^(j) p^(k-j)."""
        s = self.scale.at(t)
        out = []
        for k in range(5):
            m = sum(comb(k, j) * s[k - j] * frame.rotation[j] for j in range(k + 1))
            out.append(frame.position[k] + self.shape @ m.T)
        return tuple(out)

    def at(self, t: float, frame: FrameJet | None = None) -> Reference:
        frame = self.frame(t) if frame is None else frame
        rho = self.positions(frame, t)
        # (6b) inertial: f_r z_r = m a with a = g e3 - rho''; the jet of a needs jerk and snap.
        a = (self.gravity * E3 - rho[2], -rho[3], -rho[4])
        z, a_norm = jets.normalize(a)
        thrust = tuple(self.mass * x for x in a_norm)
        if self.heading.kind == "tilt":
            attitude = tilt.rotation(z[0])
            omega = tilt.body_rate(z[0], z[1])
            omega_dot = tilt.body_rate_derivative(z[0], z[1], z[2])
            clearance = 0.5 * (1.0 + z[0][:, 2])
        else:
            attitude, omega, omega_dot, clearance = _pinned(z, frame, self.heading)
        return Reference(
            position=rho[0],
            velocity=rho[1],
            acceleration=rho[2],
            attitude=attitude,
            angular_velocity=omega,
            angular_acceleration=omega_dot,
            thrust=thrust[0],
            thrust_rate=thrust[1],
            thrust_acceleration=thrust[2],
            heading_clearance=clearance,
        )


def _pinned(z: jets.Jet, frame: FrameJet, heading: Heading) -> tuple[Array, Array, Array, Array]:
    """R_r = [x y z] with one body axis the projection of h = R_f d orthogonal to z."""
    n = len(z[0])
    h = tuple(np.broadcast_to(r @ heading.direction, (n, 3)) for r in frame.rotation[:3])
    # u = h - (h.z) z, the part of h orthogonal to the thrust axis.
    hz = jets.dot(h, z)
    u = tuple(hk - pk for hk, pk in zip(h, jets.scale(hz, z), strict=True))
    b, u_norm = jets.normalize(u)
    if heading.body_axis == "x":
        x, y = b, jets.cross(z, b)
    else:
        y = b
        x = jets.cross(b, z)
    rot = tuple(np.stack([xk, yk, zk], axis=-1) for xk, yk, zk in zip(x, y, z, strict=True))
    rt = np.swapaxes(rot[0], -1, -2)
    omega = vee(rt @ rot[1])  # R^T R' = S(omega)
    omega_dot = vee(rt @ rot[2])  # R^T R'' + R'^T R' = S(omega'); the second term is symmetric
    return rot[0], omega, omega_dot, u_norm[0] / np.linalg.norm(heading.direction)
