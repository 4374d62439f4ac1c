"""Scenario files: pydantic models with units and ranges, loaded from JSON.

The field names are a public contract: ``name``, ``description``, ``gravity``, ``uavs``
(``mass``, ``inertia``, ``alpha``, ``beta``, ``shape``, ``initial``), ``position_edges``,
``velocity_edges``, ``formation``, ``controller`` (``sigma``, ``K_omega``, ``k``), ``duration``,
``output_dt``, ``integrator`` and (optional) ``expect``. The same models validate the GUI,
the CLI and JSON files.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from .. import files
from ..engine import runs
from ..engine.state import State
from ..errors import ScenarioError, format_errors
from ..maths import formation as fm
from ..maths import links
from ..maths import path as fpath
from ..maths.model import AXIS_X, AXIS_Y, PIN, TILT, Model, Sigma
from ..maths.saturation import coefficient
from ..maths.so3 import is_rotation, orthogonality_error
from .expect import Expectations
from .graph import Graph
from .numbers import NumberFields

# ---- physically meaningful bounds ---------------------------------------------------------
# Every number of a scenario is finite (``allow_inf_nan=False`` on every model) and bounded: far
# outside these ranges the model is meaningless for a quadrotor and floating point overflows
# (1e308 velocities, an inertia of 1e-300), so validation refuses them with the field's name.
MAX_DISTANCE = 1e5  # m: positions, origins, centres, radii (100 km)
MAX_SHAPE = 1e4  # m: offsets p_r,i in the formation frame
MAX_SPEED = 1e3  # m/s
MAX_RATE = 1e3  # rad/s: body rates omega(0)
MAX_FRAME_RATE = 1e2  # rad/s: the turn rate Omega of a circle or loop
MAX_PHASE = 1e4  # rad
MAX_GAIN = 1e4  # N m s, N m: K_omega, k
MIN_INERTIA, MAX_INERTIA = 1e-7, 1e4  # kg m^2: eigenvalues of J_i
MIN_MASS, MAX_MASS = 1e-3, 1e4  # kg
MAX_EDGES = 1_000_000

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
_Distance = Annotated[float, Field(ge=-MAX_DISTANCE, le=MAX_DISTANCE)]
_Shape = Annotated[float, Field(ge=-MAX_SHAPE, le=MAX_SHAPE)]
_Speed = Annotated[float, Field(ge=-MAX_SPEED, le=MAX_SPEED)]
_Rate = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
_Unit = Annotated[float, Field(ge=-10.0, le=10.0)]  # then the rotation check says more
_Gain = Annotated[float, Field(ge=-MAX_GAIN, le=MAX_GAIN)]
_Entry = Annotated[float, Field(ge=-MAX_INERTIA, le=MAX_INERTIA)]
#: alpha_i, beta_i of (14): a non-negative weight on a UAV's own reference.
Weight = Annotated[float, Field(ge=0, le=1e3)]

Position3 = tuple[_Distance, _Distance, _Distance]
Shape3 = tuple[_Shape, _Shape, _Shape]
Velocity3 = tuple[_Speed, _Speed, _Speed]
Rate3 = tuple[_Rate, _Rate, _Rate]
Rotation3 = tuple[
    tuple[_Unit, _Unit, _Unit], tuple[_Unit, _Unit, _Unit], tuple[_Unit, _Unit, _Unit]
]
Gain3 = tuple[_Gain, _Gain, _Gain]
GainMat3 = tuple[Gain3, Gain3, Gain3]
Inertia3 = tuple[_Entry, _Entry, _Entry]
InertiaMat3 = tuple[Inertia3, Inertia3, Inertia3]


#: A reference is rejected when |g e3 - rho_r''| (its thrust per unit mass) falls below this
#: fraction of g anywhere on the run: Proposition 15 needs f_r,i >= f_r,i^min > 0.
REFERENCE_THRUST_FLOOR = 0.02


class _Model(NumberFields):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class BoundedSigma(_Model):
    """sigma(e) = k0 kinf e / sqrt(kinf^2 + k0^2 e^T e): slope k0 at 0, bounded by kinf."""

    kind: Literal["bounded"] = "bounded"
    k0: float = Field(1.0, ge=1e-6, le=1e3, description="slope at zero (1/s^2 or 1/s)")
    kinf: float = Field(1.0, ge=1e-6, le=1e3, description="bound M_sigma, m/s^2")


class LinearSigma(_Model):
    """sigma(e) = k0 e: unbounded, so Proposition 15's thrust guarantee does not apply."""

    kind: Literal["linear"] = "linear"
    k0: float = Field(1.0, ge=1e-6, le=1e3, description="gain (1/s^2 or 1/s)")


SigmaSpec = Annotated[BoundedSigma | LinearSigma, Field(discriminator="kind")]


def _sigma_arrays(specs: list[SigmaSpec]) -> Sigma:
    k0 = np.array([s.k0 for s in specs], dtype=float)
    kinf = np.array([s.kinf if isinstance(s, BoundedSigma) else np.inf for s in specs])
    return Sigma(k0=k0, c=np.ascontiguousarray(coefficient(k0, kinf)))


def _matrix(value: object, what: str, smallest: float = 0.0, largest: float = np.inf) -> np.ndarray:
    """A 3-vector means a diagonal matrix; a 3x3 must be symmetric positive definite, with
    eigenvalues in [smallest, largest] (> 0 when smallest is 0)."""
    m = np.asarray(value, dtype=float)
    if m.shape == (3,):
        m = np.diag(m)
    if m.shape != (3, 3):
        raise ValueError(f"{what} must be a 3-vector (its diagonal) or a 3x3 matrix")
    if not np.allclose(m, m.T, rtol=0, atol=1e-9 * max(1.0, np.abs(m).max())):
        raise ValueError(f"{what} must be symmetric")
    eig = np.linalg.eigvalsh(m)
    if eig.min() <= 0:
        raise ValueError(f"{what} must be positive definite (smallest eigenvalue {eig.min():.3g})")
    if eig.min() < smallest:
        raise ValueError(
            f"{what}: smallest eigenvalue {eig.min():.3g} is below {smallest:g}, not physical"
        )
    if eig.max() > largest:
        raise ValueError(f"{what}: largest eigenvalue {eig.max():.3g} is above {largest:g}")
    return m


def _inertia_matrix(value: object) -> np.ndarray:
    return _matrix(value, "inertia", MIN_INERTIA, MAX_INERTIA)


def _k_omega_matrix(value: object) -> np.ndarray:
    return _matrix(value, "K_omega", 0.0, MAX_GAIN)


def _check_k(k: Vec3 | None) -> Vec3 | None:
    if k is None:
        return k
    if min(k) <= 0:
        raise ValueError(f"k = {list(k)}: every k_j must be positive (Theorem 6)")
    if len(set(k)) < 3:
        raise ValueError(
            f"k = {list(k)}: k1, k2, k3 must be distinct (Theorem 6: otherwise the unstable "
            "equilibria are not isolated)"
        )
    return k


def _valid_k_omega(value: object) -> object:
    _k_omega_matrix(value)
    return value


#: K_omega of (20): SPD (a 3-vector is its diagonal), eigenvalues <= 1e4; checked where used.
KOmega = Annotated[Gain3 | GainMat3, AfterValidator(_valid_k_omega)]
#: (k1, k2, k3) of (19): positive and distinct (Theorem 6).
AttitudeGains = Annotated[Gain3, AfterValidator(_check_k)]


class Initial(_Model):
    """Initial state of one UAV; a missing or null entry means "on its reference"."""

    position: Position3 | None = Field(None, description="rho(0), m, NED inertial, |x| <= 1e5")
    velocity: Velocity3 | None = Field(None, description="rho'(0), m/s, inertial, |x| <= 1e3")
    attitude: Rotation3 | None = Field(None, description="R(0), body to inertial rotation matrix")
    angular_velocity: Rate3 | None = Field(
        None, description="omega(0), rad/s, body frame, |x| <= 1e3"
    )

    @field_validator("attitude")
    @classmethod
    def _rotation(cls, v: Mat3 | None) -> Mat3 | None:
        if v is not None and not is_rotation(np.asarray(v), tol=1e-6):
            m = np.asarray(v)
            raise ValueError(
                f"not a rotation matrix: |R^T R - I| = {orthogonality_error(m):.3g}, "
                f"det R = {np.linalg.det(m):.6g} (need R^T R = I, det R = 1)"
            )
        return v


class UavController(_Model):
    """Per-UAV overrides of the controller settings; null keeps the scenario's."""

    K_omega: KOmega | None = Field(None, description="K_omega,i, N m s, SPD, <= 1e4")
    k: AttitudeGains | None = Field(
        None, description="(k1, k2, k3), N m, positive (<= 1e4) and distinct"
    )
    sigma_position: SigmaSpec | None = Field(None, description="sigma_p,i of the alpha term")
    sigma_velocity: SigmaSpec | None = Field(None, description="sigma_v,i of the beta term")


class Uav(_Model):
    mass: float = Field(1.0, ge=MIN_MASS, le=MAX_MASS, description="m_i, kg, in [1e-3, 1e4]")
    inertia: Inertia3 | InertiaMat3 = Field(
        (1.0, 1.0, 1.0),
        description="J_i, kg m^2: a 3x3 SPD matrix, or a 3-vector diagonal; eigenvalues in "
        "[1e-7, 1e4]",
    )
    alpha: Weight = Field(1.0, description="alpha_i in [0, 1e3]: weight on own position")
    beta: Weight = Field(1.0, description="beta_i in [0, 1e3]: weight on own velocity")
    shape: Shape3 = Field(
        (0.0, 0.0, 0.0), description="p_r,i, m, in the formation frame, |x| <= 1e4"
    )
    initial: Initial | None = None
    controller: UavController | None = None
    label: str | None = Field(
        None, max_length=100, description="display name (default: UAV index + 1)"
    )

    @field_validator("inertia")
    @classmethod
    def _inertia(cls, v: object) -> object:
        _inertia_matrix(v)
        return v


class HeadingSpec(_Model):
    """How R_r is completed from the thrust direction (see reference.py)."""

    kind: Literal["tilt", "pin"] = Field("tilt", description="tilt: eq. (17b); pin: body axis")
    body_axis: Literal["x", "y"] = Field("x", description="with pin: the pinned body axis")
    direction: Gain3 = Field((1.0, 0.0, 0.0), description="with pin: direction in frame F")

    @field_validator("direction")
    @classmethod
    def _nonzero(cls, v: Vec3) -> Vec3:
        if np.linalg.norm(v) < 1e-9:
            raise ValueError("direction must be non-zero")
        return v


class Breathing(_Model):
    """p_r,i(t) = (1 + amplitude sin(2 pi t / period + phase)) p_r,i."""

    amplitude: float = Field(0.0, ge=0, lt=1, description="relative amplitude, in [0, 1)")
    period: float = Field(10.0, ge=0.1, le=1e6, description="s, in [0.1, 1e6]")
    phase: float = Field(0.0, ge=-MAX_PHASE, le=MAX_PHASE, description="rad")


class _Formation(_Model):
    heading: HeadingSpec = HeadingSpec()
    breathing: Breathing = Breathing()


class LineFormation(_Formation):
    kind: Literal["line"] = "line"
    velocity: Velocity3 = Field((1.0, 0.0, 0.0), description="rho_f', m/s; R_f = I")
    origin: Position3 = Field((0.0, 0.0, 0.0), description="rho_f(0), m")

    def motion(self) -> tuple[int, np.ndarray]:
        """formation.LINE and its parameters (formation.py)."""
        return fm.LINE, np.array([*self.origin, *self.velocity, 0.0, 0.0, 0.0], float)


class _Periodic(_Formation):
    """A frame centre going round a circle of ``radius`` at a constant rate."""

    radius: float = Field(5.0, gt=0, le=MAX_DISTANCE, description="m")

    @field_validator("angular_velocity", check_fields=False)
    @classmethod
    def _nonzero(cls, v: float) -> float:
        if abs(v) < 1e-4:
            raise ValueError(
                "angular_velocity must be non-zero, at least 1e-4 rad/s in magnitude (use kind "
                "'line' for no turn)"
            )
        return v

    def motion(self) -> tuple[int, np.ndarray]:
        """formation.CIRCLE or LOOP and its parameters (formation.py)."""
        params = [*self.center, 0.0, 0.0, 0.0, self.radius, self.angular_velocity, self.phase]
        return fm.CIRCLE if self.kind == "circle" else fm.LOOP, np.array(params, float)


class CircleFormation(_Periodic):
    kind: Literal["circle"] = "circle"
    center: Position3 = Field((0.0, 0.0, -5.0), description="m; the circle is horizontal")
    angular_velocity: float = Field(
        0.3,
        ge=-MAX_FRAME_RATE,
        le=MAX_FRAME_RATE,
        description="Omega, rad/s, non-zero, |Omega| <= 100; R_f turns with it",
    )
    phase: float = Field(0.0, ge=-MAX_PHASE, le=MAX_PHASE, description="rad")


class LoopFormation(_Periodic):
    kind: Literal["loop"] = "loop"
    center: Position3 = Field((0.0, 0.0, -10.0), description="m; the loop is in the x-z plane")
    angular_velocity: float = Field(
        2.0,
        ge=-MAX_FRAME_RATE,
        le=MAX_FRAME_RATE,
        description="Omega, rad/s, |Omega| <= 100; radius Omega^2 > g keeps the thrust positive "
        "at the top",
    )
    phase: float = Field(
        0.0, ge=-MAX_PHASE, le=MAX_PHASE, description="rad; 0 starts at the bottom"
    )


#: Slowest horizontal speed a route may have anywhere (m/s): R_f yaws with the horizontal
#: velocity, so the heading is undefined where it vanishes (path.py).
PATH_MIN_SPEED = 0.05


class PathFormation(_Formation):
    """A route through waypoints: rho_f a C^6 spline, R_f yawing with the velocity (path.py)."""

    kind: Literal["path"] = "path"
    waypoints: list[Position3] = Field(
        ..., min_length=2, max_length=1000, description="m, NED; the frame centre passes each"
    )
    times: list[Annotated[float, Field(ge=0, le=1e6)]] | None = Field(
        None,
        description="s, increasing from 0: one per waypoint (closed: one more, back at the "
        "first); or give speed",
    )
    speed: float | None = Field(
        None,
        ge=PATH_MIN_SPEED,
        le=MAX_SPEED,
        description="cruise speed, m/s, at least 0.05: the times then follow the chord lengths",
    )
    closed: bool = Field(
        False, description="true: the route returns to its first waypoint, and repeats"
    )

    @model_validator(mode="after")
    def _check_route(self) -> PathFormation:
        if (self.times is None) == (self.speed is None):
            raise ValueError("give either times (one per waypoint) or a cruise speed")
        points = np.asarray(self.waypoints, dtype=float)
        if self.closed:
            if len(points) < 3:
                raise ValueError("a closed route needs at least 3 waypoints")
            points = np.vstack([points, points[:1]])
        for k, chord in enumerate(np.linalg.norm(np.diff(points, axis=0), axis=1)):
            if chord < 1e-6:
                j = (k + 1) % len(self.waypoints)
                raise ValueError(f"waypoints[{k}] and waypoints[{j}] coincide")
        if self.times is not None:
            if len(self.times) != len(points):
                extra = " (closed: one more, back at the first)" if self.closed else ""
                raise ValueError(f"times: {len(self.times)} given, {len(points)} needed{extra}")
            if self.times[0] != 0.0:
                raise ValueError("times: the route starts at t = 0")
            for k in range(1, len(self.times)):
                if not self.times[k] > self.times[k - 1]:
                    raise ValueError(f"times[{k}] = {self.times[k]} s is not after times[{k - 1}]")
        self._check_spline()
        return self

    def _check_spline(self) -> None:
        """The spline through the waypoints exists and is finite. scipy refuses some knots
        ("Colocation matrix is singular" for times 1e-300 apart; NaN when they overflow) and
        warns of others (an ill-conditioned system: a route that is not the one asked for):
        the error names the field the knots come from, times or (with a speed) the
        waypoints."""
        import warnings

        from scipy.linalg import LinAlgWarning

        field = "times" if self.times is not None else "waypoints"
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("error", LinAlgWarning)
                params = self.motion()[1]
            reason = None if np.isfinite(params).all() else "its coefficients are not finite"
        except (ValueError, ArithmeticError, np.linalg.LinAlgError, LinAlgWarning) as exc:
            reason = str(exc).rstrip(".")
        if reason is not None:
            spread = "times" if field == "times" else "chords between the waypoints"
            raise located_error(
                type(self).__name__,
                (field,),
                f"no smooth route passes the waypoints at these times ({reason}): make the "
                f"{spread} less uneven (the shortest against the longest)",
                getattr(self, field),
            )

    def knots(self) -> np.ndarray:
        """The time at each waypoint (closed: and back at the first), s."""
        points = np.asarray(self.waypoints, dtype=float)
        return fpath.knot_times(points, self.times, self.speed, self.closed)

    def motion(self) -> tuple[int, np.ndarray]:
        """formation.PATH and the packed spline (path.py)."""
        return fm.PATH, fpath.fit(
            np.asarray(self.waypoints, dtype=float), self.knots(), self.closed
        )

    def segment_at(self, t: float) -> str:
        """Which stretch of the route t falls in, for messages: 'waypoints[2] to waypoints[3]'."""
        knots = self.knots()
        if self.closed:
            t = t % (knots[-1] - knots[0])
        k = int(np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2))
        return f"waypoints[{k}] and waypoints[{(k + 1) % len(self.waypoints)}]"


FormationSpec = Annotated[
    LineFormation | CircleFormation | LoopFormation | PathFormation, Field(discriminator="kind")
]


class ControllerSpec(_Model):
    sigma: SigmaSpec = Field(BoundedSigma(), description="default sigma for every term of (14)")
    sigma_position: SigmaSpec | None = Field(None, description="sigma_p,i (alpha term)")
    sigma_velocity: SigmaSpec | None = Field(None, description="sigma_v,i (beta term)")
    sigma_position_edge: SigmaSpec | None = Field(None, description="sigma_p,ij, all edges")
    sigma_velocity_edge: SigmaSpec | None = Field(None, description="sigma_v,ij, all edges")
    K_omega: KOmega = Field(
        (1.0, 1.0, 1.0), description="K_omega, N m s, SPD (or diag), eigenvalues <= 1e4"
    )
    k: AttitudeGains = Field(
        (0.9, 1.0, 1.1), description="(k1, k2, k3), N m, positive (<= 1e4) and distinct"
    )


class IntegratorSpec(_Model):
    method: Literal["rk4", "dop853"] = Field(
        "dop853", description="rk4: fixed-step Lie-group RK4 (RKMK4); dop853: adaptive"
    )
    dt: float = Field(
        0.002,
        ge=1e-6,
        le=0.1,
        description="rk4 step, s, in [1e-6, 0.1] (reduced to divide output_dt)",
    )
    rtol: float = Field(
        1e-8, ge=1e-13, le=0.1, description="dop853 relative tolerance, in [1e-13, 0.1]"
    )
    atol: float = Field(
        1e-10, ge=1e-15, le=1.0, description="dop853 absolute tolerance, in [1e-15, 1]"
    )


class MetricsSpec(_Model):
    formation_tolerance: float = Field(
        0.05,
        gt=0,
        le=MAX_DISTANCE,
        description="m; 'formed' when max_ij |p_e,i - p_e,j| stays below it",
    )
    tracking_tolerance: float = Field(
        0.05,
        gt=0,
        le=MAX_DISTANCE,
        description="m; 'tracking' when max_i |p_e,i| stays below it",
    )


class BernoulliLoss(_Model):
    """Each packet on each link is lost independently with probability p."""

    kind: Literal["bernoulli"] = "bernoulli"
    p: float = Field(..., ge=0, le=1, description="loss probability per packet, in [0, 1]")


class GilbertElliottLoss(_Model):
    """Bursty loss: each link is a two-state Markov channel that moves at every packet
    (good -> bad with p_good_to_bad, bad -> good with p_bad_to_good) and loses the packet with
    its state's probability. Mean burst of the bad state: 1 / p_bad_to_good packets."""

    kind: Literal["gilbert_elliott"] = "gilbert_elliott"
    p_good_to_bad: float = Field(..., ge=0, le=1, description="per packet, in [0, 1]")
    p_bad_to_good: float = Field(..., gt=0, le=1, description="per packet, in (0, 1]")
    loss_good: float = Field(0.0, ge=0, le=1, description="loss probability when good")
    loss_bad: float = Field(1.0, ge=0, le=1, description="loss probability when bad")

    def mean_loss(self) -> float:
        """The stationary loss probability."""
        bad = self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)
        return (1 - bad) * self.loss_good + bad * self.loss_bad


LossSpec = Annotated[BernoulliLoss | GilbertElliottLoss, Field(discriminator="kind")]


class RangeSpec(_Model):
    """A link exists only while |rho_i - rho_j| < radius; once down it comes back when the
    distance falls below radius - hysteresis (checked at each broadcast)."""

    radius: float = Field(..., gt=0, le=MAX_DISTANCE, description="r, m")
    hysteresis: float = Field(0.0, ge=0, le=MAX_DISTANCE, description="m, below radius")

    @model_validator(mode="after")
    def _below(self) -> RangeSpec:
        if self.hysteresis >= self.radius:
            raise ValueError(
                f"hysteresis = {self.hysteresis} m must be below radius = {self.radius} m"
            )
        return self


class ObserverSpec(_Model):
    """Remark 16's observer of a neighbour's v_e,j from its positions (links.py): both error
    poles at -bandwidth (l1 = 2 bandwidth, l2 = bandwidth^2)."""

    bandwidth: float = Field(30.0, gt=0, le=1e3, description="lambda, rad/s, in (0, 1e3]")


class CommunicationSpec(_Model):
    """What each UAV receives from its neighbours (links.py). No section, or the defaults:
    ideal links, the exact controller."""

    messages: Literal["state", "position"] = Field(
        "state",
        description="state: p_e, v_e and their first two derivatives; position: p_e only, "
        "velocities from an observer (Remark 16, needs B = A)",
    )
    rate: float | None = Field(
        None, gt=0, le=1e4, description="broadcast rate, Hz, in (0, 1e4]; null: continuous"
    )
    hold: Literal["zero_order", "taylor"] = Field(
        "zero_order",
        description="between messages: hold each value, or extrapolate it (Taylor, order 2)",
    )
    delay: float = Field(0.0, ge=0, le=10, description="s, in [0, 10]; needs a rate")
    loss: LossSpec | None = Field(None, description="packet loss; null: none (needs a rate)")
    range: RangeSpec | None = Field(None, description="range-limited links (needs a rate)")
    observer: ObserverSpec = Field(ObserverSpec(), description="with messages 'position'")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of the packet losses")

    @model_validator(mode="after")
    def _consistent(self) -> CommunicationSpec:
        if self.rate is None:
            for name, value in (("delay", self.delay), ("loss", self.loss), ("range", self.range)):
                if value:
                    raise ValueError(
                        f"{name} needs a broadcast rate (rate: null means continuous links)"
                    )
        if self.messages == "position" and self.hold == "taylor":
            raise ValueError(
                "hold 'taylor' extrapolates with the communicated derivatives; position "
                "messages carry none (use zero_order)"
            )
        return self

    @property
    def ideal(self) -> bool:
        """Continuous, complete state messages: the exact controller."""
        return self.messages == "state" and self.rate is None

    @property
    def sampled(self) -> bool:
        return self.rate is not None


Edge = tuple[int, int]


class Scenario(_Model):
    """A complete, validated description of one run."""

    name: str = Field(..., min_length=1, max_length=200)
    description: str | None = Field(None, max_length=20_000)
    gravity: float = Field(9.81, ge=0.01, le=100, description="g, m/s^2 (NED: +g e3 is down)")
    uavs: list[Uav] = Field(..., min_length=1, max_length=20000)
    position_edges: list[Edge] = Field(
        default_factory=list, max_length=MAX_EDGES, description="a_ij = 1, 0-based indices"
    )
    velocity_edges: list[Edge] | None = Field(
        None,
        max_length=MAX_EDGES,
        description="b_ij = 1, 0-based indices; null means the same as position_edges",
    )
    formation: FormationSpec = LineFormation()
    controller: ControllerSpec = ControllerSpec()
    duration: float = Field(30.0, gt=0, le=1e5, description="s")
    output_dt: float = Field(
        0.01, ge=1e-6, le=1e5, description="sampling interval of the results, s (>= 1e-6)"
    )
    integrator: IntegratorSpec = IntegratorSpec()
    communication: CommunicationSpec | None = Field(
        None, description="links between the UAVs (links.py); null: ideal, the exact controller"
    )
    metrics: MetricsSpec = MetricsSpec()
    expect: Expectations | None = Field(
        None, description="what the run must satisfy (the check command); null: nothing"
    )

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        n = len(self.uavs)
        if self.expect is not None:
            self.expect.check_indices(n)
        for field in ("position_edges", "velocity_edges"):
            for idx, (i, j) in enumerate(getattr(self, field) or []):
                for node in (i, j):
                    if not 0 <= node < n:
                        raise ValueError(
                            f"{field}[{idx}] = [{i}, {j}]: index {node} does not exist "
                            f"(indices are 0-based, there are {n} UAVs: 0 to {n - 1})"
                        )
                if i == j:
                    raise ValueError(f"{field}[{idx}] = [{i}, {j}]: self-loop (i == j)")
        if self.output_dt > self.duration:
            raise ValueError(f"output_dt = {self.output_dt} s is longer than duration")
        _check_communication(self)
        if isinstance(self.formation, PathFormation):
            _check_route(self)
        _check_reference(self)
        return self

    # ---- derived views -------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.uavs)

    @property
    def effective_velocity_edges(self) -> list[Edge]:
        return self.position_edges if self.velocity_edges is None else self.velocity_edges

    def model(self) -> Model:
        """The parameters of the closed loop, as the compiled maths reads them."""
        f = self.formation
        h = f.heading
        gp = Graph.from_edges(self.n, self.position_edges)
        gv = Graph.from_edges(self.n, self.effective_velocity_edges)
        inertia = np.array([_inertia_matrix(u.inertia) for u in self.uavs])
        motion, params = f.motion()
        return Model(
            motion=motion,
            motion_params=params,
            scale_params=np.array([f.breathing.amplitude, f.breathing.period, f.breathing.phase]),
            heading=TILT if h.kind == "tilt" else PIN,
            body_axis=AXIS_X if h.body_axis == "x" else AXIS_Y,
            direction=np.array(h.direction, dtype=float),
            shape=np.array([u.shape for u in self.uavs], dtype=float).reshape(-1, 3),
            mass=np.array([u.mass for u in self.uavs], dtype=float),
            inertia=inertia,
            inertia_inv=np.ascontiguousarray(np.linalg.inv(inertia)),
            gravity=float(self.gravity),
            position_edges=np.ascontiguousarray(gp.edges.reshape(-1, 2), dtype=np.int64),
            velocity_edges=np.ascontiguousarray(gv.edges.reshape(-1, 2), dtype=np.int64),
            **self.gain_arrays(len(gp.edges), len(gv.edges)),
        )

    @property
    def messages_needed(self) -> bool:
        """Whether the run needs the message layer (a communication section that is not the
        ideal one); otherwise it runs the exact controller, as without the section."""
        return self.communication is not None and not self.communication.ideal

    def network(self, model: Model | None = None) -> links.Network:
        """The communication settings as the compiled maths reads them (ideal by default)."""
        model = self.model() if model is None else model
        return network(self.communication or CommunicationSpec(), model)

    def gain_arrays(
        self, position_edges: int, velocity_edges: int, fields: Iterable[str] | None = None
    ) -> dict[str, object]:
        """The Model's gain fields (alpha, beta, the sigmas, K_omega, k; ``fields``: only
        those) for graphs of that many edges: what a gain change replaces (``gains.py``)."""
        c = self.controller
        per = [u.controller or UavController() for u in self.uavs]
        pe = c.sigma_position_edge or c.sigma
        ve = c.sigma_velocity_edge or c.sigma
        matrix = functools.cache(_k_omega_matrix)  # most UAVs share one K_omega: check it once
        makers = {
            "alpha": lambda: np.array([u.alpha for u in self.uavs], dtype=float),
            "beta": lambda: np.array([u.beta for u in self.uavs], dtype=float),
            "sigma_p": lambda: _sigma_arrays(
                [o.sigma_position or c.sigma_position or c.sigma for o in per]
            ),
            "sigma_v": lambda: _sigma_arrays(
                [o.sigma_velocity or c.sigma_velocity or c.sigma for o in per]
            ),
            "sigma_pe": lambda: _sigma_arrays([pe] * position_edges),
            "sigma_ve": lambda: _sigma_arrays([ve] * velocity_edges),
            "K_omega": lambda: np.array([matrix(o.K_omega or c.K_omega) for o in per]),
            "k": lambda: np.array([o.k or c.k for o in per], dtype=float).reshape(-1, 3),
        }
        wanted = makers.keys() if fields is None else set(fields)
        return {name: make() for name, make in makers.items() if name in wanted}

    def initial_state(self, model: Model | None = None) -> State:
        """The state at t = 0; missing initial entries are taken from the reference."""
        model = self.model() if model is None else model
        _, ref = runs.reference_at(model, 0.0)
        pos, vel = ref.position.copy(), ref.velocity.copy()
        att, omega = ref.attitude.copy(), ref.angular_velocity.copy()
        for i, u in enumerate(self.uavs):
            init = u.initial
            if init is None:
                continue
            if init.position is not None:
                pos[i] = init.position
            if init.velocity is not None:
                vel[i] = init.velocity
            if init.attitude is not None:
                att[i] = init.attitude
            if init.angular_velocity is not None:
                omega[i] = init.angular_velocity
        return State(0.0, pos, vel, att, omega)

    # ---- files ---------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario file; every failure is a ScenarioError naming it."""
        return cls.from_data(files.read_json(path, ScenarioError), source=str(path))

    @classmethod
    def from_json(cls, text: str, source: str = "scenario") -> Scenario:
        try:
            data = files.parse_json(text, source)
        except files.InputFileError as exc:
            raise ScenarioError(str(exc)) from exc
        return cls.from_data(data, source=source)

    @classmethod
    def from_data(cls, data: object, source: str = "scenario") -> Scenario:
        """Validate parsed JSON (or any plain data); ScenarioError names each bad field."""
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ScenarioError(format_errors(exc, source)) from exc
        except (ValueError, ArithmeticError, RecursionError) as exc:
            # A check that overflows on a legal-looking number: still bad input, not a bug.
            raise ScenarioError(f"{source}: invalid scenario: {exc}") from exc

    def to_json(self) -> str:
        return self.model_dump_json(indent=2, exclude_none=True)


def network(spec: CommunicationSpec, model: Model) -> links.Network:
    """links.Network from a communication section and the model's edge lists."""
    a = [tuple(e) for e in model.position_edges.tolist()]
    b = [tuple(e) for e in model.velocity_edges.tolist()]
    pairs = sorted(set(a) | set(b))
    where_a = {e: k for k, e in enumerate(a)}
    where_b = {e: k for k, e in enumerate(b)}
    loss, params = links.NO_LOSS, [0.0, 0.0, 1.0, 0.0, 1.0]
    if isinstance(spec.loss, BernoulliLoss):
        loss, params[0] = links.BERNOULLI, spec.loss.p
    elif isinstance(spec.loss, GilbertElliottLoss):
        g = spec.loss
        loss, params = links.GILBERT_ELLIOTT, [0.0, g.p_good_to_bad, g.p_bad_to_good,
                                                g.loss_good, g.loss_bad]  # fmt: skip
    period = 1.0 / spec.rate if spec.rate else np.inf
    lam = spec.observer.bandwidth
    return links.Network(
        mode=links.POSITION if spec.messages == "position" else links.STATE,
        continuous=int(spec.rate is None),
        period=float(period),
        hold=links.TAYLOR if spec.hold == "taylor" else links.ZERO_ORDER,
        delay=float(spec.delay),
        loss=loss,
        loss_params=np.array(params, dtype=float),
        radius=float(spec.range.radius) if spec.range else np.inf,
        hysteresis=float(spec.range.hysteresis) if spec.range else 0.0,
        seed=int(spec.seed),
        gain_p=2.0 * lam,
        gain_v=lam * lam,
        pairs=np.array(pairs, dtype=np.int64).reshape(-1, 2),
        pair_position_edge=np.array([where_a.get(p, -1) for p in pairs], dtype=np.int64),
        pair_velocity_edge=np.array([where_b.get(p, -1) for p in pairs], dtype=np.int64),
        in_flight=int(np.ceil(spec.delay / period)) + 2 if spec.rate else 2,
    )


def _check_communication(s: Scenario) -> None:
    c = s.communication
    if c is None:
        return
    if c.messages == "position":
        a = {tuple(sorted(e)) for e in s.position_edges}
        b = {tuple(sorted(e)) for e in s.effective_velocity_edges}
        if not b <= a:
            raise ValueError(
                "communication.messages: position-only messages estimate v_e,j from the "
                "positions received over A, so every velocity edge must be a position edge "
                "(Remark 16: B = A); set velocity_edges to null"
            )
    if not c.ideal and s.integrator.method != "rk4":
        raise ValueError(
            "integrator.method: links other than ideal are integrated with fixed steps "
            "aligned with the message times (the closed loop is hybrid; the observer's state "
            "is integrated with it): use method 'rk4' (dt is the largest step)"
        )


def located_error(model: str, loc: tuple, message: str, value: object) -> ValidationError:
    """A validation error at ``loc`` (relative to the model being validated), for a check
    that spans several fields: pydantic then reports it at that field (``formation.path.times``)
    rather than at the model."""
    error = PydanticCustomError("value_error", "{reason}", {"reason": message})
    return ValidationError.from_exception_data(
        model, [InitErrorDetails(type=error, loc=loc, input=value)]
    )


def reference_sample_times(scenario: Scenario) -> np.ndarray:
    """Times at which the reference is checked: the run, and one period of each periodic part."""
    times = [np.linspace(0.0, scenario.duration, 801)]
    f = scenario.formation
    if isinstance(f, CircleFormation | LoopFormation):
        times.append(np.linspace(0.0, 2 * np.pi / abs(f.angular_velocity), 241))
    if isinstance(f, PathFormation):  # 40 samples on every stretch the run flies
        knots = f.knots()
        times += [np.linspace(a, b, 41) for a, b in itertools.pairwise(knots)]
    if f.breathing.amplitude > 0:
        times.append(np.linspace(0.0, f.breathing.period, 241))
    return np.unique(np.concatenate(times))


def _check_route(s: Scenario) -> None:
    """An open route must last the run; the heading along any route needs horizontal speed."""
    f = s.formation
    assert isinstance(f, PathFormation)
    end = float(f.knots()[-1])
    if not f.closed and s.duration > end + 1e-9:
        raise ValueError(
            f"formation: the route ends at t = {end:.4g} s, before duration = {s.duration:g} s: "
            "shorten the run, add waypoints, or close the route (closed: true)"
        )
    times = reference_sample_times(s)
    with np.errstate(all="ignore"):
        speed = fpath.horizontal_speed(s.formation.motion()[1], times)
    speed = np.where(np.isnan(speed), -np.inf, speed)  # NaN (an overflow) is no speed either
    slowest = int(np.argmin(speed))
    if speed[slowest] < PATH_MIN_SPEED:
        raise ValueError(
            f"formation: between {f.segment_at(float(times[slowest]))} the route's horizontal "
            f"speed falls to {speed[slowest]:.3g} m/s (t = {times[slowest]:.3g} s); the "
            "formation yaws with it, so it must stay above "
            f"{PATH_MIN_SPEED} m/s: move the waypoints apart horizontally or slow the climb"
        )


def reference_thrust_per_mass(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per UAV over the sample times: min |g e3 - rho_r''| (= f_r,i^min / m_i), the time of
    that minimum, and the smallest heading clearance (distance from the heading singularity)."""
    return runs.reference_extrema(scenario.model(), reference_sample_times(scenario))


def _check_reference(s: Scenario) -> None:
    per_mass, when, clearance = reference_thrust_per_mass(s)
    floor = REFERENCE_THRUST_FLOOR * s.gravity
    bad = np.flatnonzero(per_mass < floor)
    if len(bad):
        i = int(bad[0])
        thrust = per_mass[i] * s.uavs[i].mass
        where = ""
        if isinstance(s.formation, PathFormation):
            where = f" (between {s.formation.segment_at(float(when[i]))})"
        raise ValueError(
            f"formation: the reference thrust of UAV {i + 1} drops to {thrust:.3g}"
            f" N at t = {when[i]:.3g} s{where}; Proposition 15 needs f_r,i bounded away from "
            f"zero (at least {REFERENCE_THRUST_FLOOR:.0%} of m g here)"
        )
    bad = np.flatnonzero(clearance < 0.02)
    if len(bad):
        i = int(bad[0])
        h = s.formation.heading
        hint = (
            "the 'tilt' heading is singular in inverted flight; use heading kind 'pin'"
            if h.kind == "tilt"
            else "the pinned direction becomes parallel to the thrust"
        )
        if isinstance(s.formation, PathFormation):
            hint += (
                "; on a route this means the reference turns upside down somewhere: a dive or "
                "a turn that needs more than gravity (slow the route down)"
            )
        raise ValueError(
            f"formation.heading: the reference attitude of UAV {i + 1} is singular: {hint}"
        )
