"""Motion of the formation frame F (section 3.2) and the time scaling of the shape.

Each motion gives rho_f(t) and R_f(t) with their first four time derivatives in closed form:
the references are built by differential flatness (reference.py), and the reference body rate
derivative needs the snap of rho_r = rho_f + R_f p_r.

- ``line``:   rho_f = origin + velocity t,  R_f = I.
- ``circle``: the centre goes round a horizontal circle, R_f = Rz(theta + pi/2) keeps the frame's
  x axis along the velocity, so omega_f = (0, 0, Omega) != 0.
- ``loop``:   a vertical loop in the inertial x-z plane, R_f = Ry(theta) pitches with the path, so
  the frame (and the formation in it) is upside down at the top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .jets import Array, Jet
from .so3 import vee

ORDER = 4  # derivatives of rho_f and R_f the references need (snap)


def _harmonic(theta: float, rate: float, k: int) -> tuple[float, float]:
    """k-th time derivative of (cos theta, sin theta) for theta = rate t + const."""
    shifted = theta + k * np.pi / 2.0
    return rate**k * np.cos(shifted), rate**k * np.sin(shifted)


@dataclass(frozen=True)
class FrameJet:
    """rho_f and R_f with derivatives 0..4 at one instant."""

    position: Jet  # 5 arrays (3,)
    rotation: Jet  # 5 arrays (3, 3)

    @property
    def omega(self) -> Array:
        """omega_f with R_f^T dR_f/dt = S(omega_f)."""
        return vee(self.rotation[0].T @ self.rotation[1])

    @property
    def omega_dot(self) -> Array:
        """d omega_f/dt = vee(R_f^T R_f''): the symmetric part R_f'^T R_f' drops out."""
        return vee(self.rotation[0].T @ self.rotation[2])


@dataclass(frozen=True)
class Line:
    velocity: Array
    origin: Array

    def at(self, t: float) -> FrameJet:
        zero = np.zeros(3)
        pos = (self.origin + self.velocity * t, self.velocity.copy(), zero, zero, zero)
        rot = (np.eye(3), *tuple(np.zeros((3, 3)) for _ in range(ORDER)))
        return FrameJet(pos, rot)


@dataclass(frozen=True)
class Circle:
    center: Array
    radius: float
    angular_velocity: float  # rad/s, positive turns from x towards y (clockwise seen from above)
    phase: float

    def at(self, t: float) -> FrameJet:
        theta = self.angular_velocity * t + self.phase
        heading = theta + np.copysign(np.pi / 2.0, self.angular_velocity)
        pos, rot = [], []
        for k in range(ORDER + 1):
            c, s = _harmonic(theta, self.angular_velocity, k)
            p = self.radius * np.array([c, s, 0.0])
            pos.append(p + (self.center if k == 0 else 0.0))
            ch, sh = _harmonic(heading, self.angular_velocity, k)
            r = np.zeros((3, 3))
            r[:2, :2] = [[ch, -sh], [sh, ch]]
            r[2, 2] = 1.0 if k == 0 else 0.0
            rot.append(r)
        return FrameJet(tuple(pos), tuple(rot))


@dataclass(frozen=True)
class Loop:
    center: Array
    radius: float
    angular_velocity: float  # rad/s, positive: forward (+x) at the bottom, upward (-z) after
    phase: float  # 0 starts at the bottom of the loop

    def at(self, t: float) -> FrameJet:
        theta = self.angular_velocity * t + self.phase
        pos, rot = [], []
        for k in range(ORDER + 1):
            c, s = _harmonic(theta, self.angular_velocity, k)
            # rho_f = center + r (sin theta, 0, cos theta): below the centre at theta = 0 (NED).
            p = self.radius * np.array([s, 0.0, c])
            pos.append(p + (self.center if k == 0 else 0.0))
            # R_f = Ry(theta): x axis along the path, z axis pointing away from the centre.
            r = np.array([[c, 0.0, s], [0.0, 0.0, 0.0], [-s, 0.0, c]])
            r[1, 1] = 1.0 if k == 0 else 0.0
            rot.append(r)
        return FrameJet(tuple(pos), tuple(rot))


FrameMotion = Line | Circle | Loop


@dataclass(frozen=True)
class ShapeScale:
    """s(t) = 1 + amplitude sin(2 pi t / period + phase): p_r,i(t) = s(t) p_r,i (a breathing
    formation); amplitude 0 is the constant shape."""

    amplitude: float = 0.0
    period: float = 1.0
    phase: float = 0.0

    def at(self, t: float) -> tuple[float, ...]:
        rate = 2.0 * np.pi / self.period
        theta = rate * t + self.phase
        out = [1.0 + self.amplitude * np.sin(theta)]
        for k in range(1, ORDER + 1):
            out.append(self.amplitude * _harmonic(theta, rate, k)[1])
        return tuple(out)
