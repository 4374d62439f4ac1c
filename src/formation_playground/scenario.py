"""Scenario files: pydantic models with units and ranges, loaded from JSON.

The field names are a public contract (issue 2): ``name``, ``description``, ``gravity``, ``uavs``
(``mass``, ``inertia``, ``alpha``, ``beta``, ``shape``, ``initial``), ``position_edges``,
``velocity_edges``, ``formation``, ``controller`` (``sigma``, ``K_omega``, ``k``), ``duration``,
``output_dt`` and ``integrator``. The same models validate the GUI, the CLI and JSON files.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from . import closed_loop
from . import formation as fm
from . import path as fpath
from .graph import Graph
from .model import AXIS_X, AXIS_Y, PIN, TILT, Model, Sigma
from .saturation import coefficient
from .so3 import is_rotation, orthogonality_error
from .state import State

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: A reference is rejected when |g e3 - rho_r''| (its thrust per unit mass) falls below this
#: fraction of g anywhere on the run: Proposition 15 needs f_r,i >= f_r,i^min > 0.
REFERENCE_THRUST_FLOOR = 0.02


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BoundedSigma(_Model):
    """sigma(e) = k0 kinf e / sqrt(kinf^2 + k0^2 e^T e): slope k0 at 0, bounded by kinf."""

    kind: Literal["bounded"] = "bounded"
    k0: float = Field(1.0, gt=0, le=1e3, description="slope at zero (1/s^2 or 1/s)")
    kinf: float = Field(1.0, gt=0, le=1e3, description="bound M_sigma, m/s^2")


class LinearSigma(_Model):
    """sigma(e) = k0 e: unbounded, so Proposition 15's thrust guarantee does not apply."""

    kind: Literal["linear"] = "linear"
    k0: float = Field(1.0, gt=0, le=1e3, description="gain (1/s^2 or 1/s)")


SigmaSpec = Annotated[BoundedSigma | LinearSigma, Field(discriminator="kind")]


def _sigma_arrays(specs: list[SigmaSpec]) -> Sigma:
    k0 = np.array([s.k0 for s in specs], dtype=float)
    kinf = np.array([s.kinf if isinstance(s, BoundedSigma) else np.inf for s in specs])
    return Sigma(k0=k0, c=np.ascontiguousarray(coefficient(k0, kinf)))


def _matrix(value: object, what: str) -> np.ndarray:
    """A 3-vector means a diagonal matrix; a 3x3 must be symmetric positive definite."""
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
    return m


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


class Initial(_Model):
    """Initial state of one UAV; a missing or null entry means "on its reference"."""

    position: Vec3 | None = Field(None, description="rho(0), m, NED inertial")
    velocity: Vec3 | None = Field(None, description="rho'(0), m/s, inertial")
    attitude: Mat3 | None = Field(None, description="R(0), body to inertial rotation matrix")
    angular_velocity: Vec3 | None = Field(None, description="omega(0), rad/s, body frame")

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

    K_omega: Vec3 | Mat3 | None = Field(None, description="K_omega,i, N m s")
    k: Vec3 | None = Field(None, description="(k1, k2, k3), N m, positive and distinct")
    sigma_position: SigmaSpec | None = Field(None, description="sigma_p,i of the alpha term")
    sigma_velocity: SigmaSpec | None = Field(None, description="sigma_v,i of the beta term")

    @field_validator("K_omega")
    @classmethod
    def _k_omega(cls, v: object) -> object:
        if v is not None:
            _matrix(v, "K_omega")
        return v

    @field_validator("k")
    @classmethod
    def _k(cls, v: Vec3 | None) -> Vec3 | None:
        return _check_k(v)


class Uav(_Model):
    mass: float = Field(1.0, gt=0, le=1e4, description="m_i, kg")
    inertia: Vec3 | Mat3 = Field(
        (1.0, 1.0, 1.0), description="J_i, kg m^2: a 3x3 SPD matrix, or a 3-vector diagonal"
    )
    alpha: float = Field(1.0, ge=0, le=1e3, description="alpha_i >= 0: weight on own position")
    beta: float = Field(1.0, ge=0, le=1e3, description="beta_i >= 0: weight on own velocity")
    shape: Vec3 = Field((0.0, 0.0, 0.0), description="p_r,i, m, in the formation frame")
    initial: Initial | None = None
    controller: UavController | None = None
    label: str | None = Field(None, description="display name (default: UAV index + 1)")

    @field_validator("inertia")
    @classmethod
    def _inertia(cls, v: object) -> object:
        _matrix(v, "inertia")
        return v


class HeadingSpec(_Model):
    """How R_r is completed from the thrust direction (see reference.py)."""

    kind: Literal["tilt", "pin"] = Field("tilt", description="tilt: eq. (17b); pin: body axis")
    body_axis: Literal["x", "y"] = Field("x", description="with pin: the pinned body axis")
    direction: Vec3 = Field((1.0, 0.0, 0.0), description="with pin: direction in frame F")

    @field_validator("direction")
    @classmethod
    def _nonzero(cls, v: Vec3) -> Vec3:
        if np.linalg.norm(v) < 1e-9:
            raise ValueError("direction must be non-zero")
        return v


class Breathing(_Model):
    """p_r,i(t) = (1 + amplitude sin(2 pi t / period + phase)) p_r,i."""

    amplitude: float = Field(0.0, ge=0, lt=1, description="relative amplitude, in [0, 1)")
    period: float = Field(10.0, gt=0, description="s")
    phase: float = Field(0.0, description="rad")


class _Formation(_Model):
    heading: HeadingSpec = HeadingSpec()
    breathing: Breathing = Breathing()


class LineFormation(_Formation):
    kind: Literal["line"] = "line"
    velocity: Vec3 = Field((1.0, 0.0, 0.0), description="rho_f', m/s; R_f = I")
    origin: Vec3 = Field((0.0, 0.0, 0.0), description="rho_f(0), m")

    def motion(self) -> tuple[int, np.ndarray]:
        """formation.LINE and its parameters (formation.py)."""
        return fm.LINE, np.array([*self.origin, *self.velocity, 0.0, 0.0, 0.0], float)


class _Periodic(_Formation):
    """A frame centre going round a circle of ``radius`` at a constant rate."""

    radius: float = Field(5.0, gt=0, description="m")

    @field_validator("angular_velocity", check_fields=False)
    @classmethod
    def _nonzero(cls, v: float) -> float:
        if v == 0:
            raise ValueError("angular_velocity must be non-zero (use kind 'line' for no turn)")
        return v

    def motion(self) -> tuple[int, np.ndarray]:
        """formation.CIRCLE or LOOP and its parameters (formation.py)."""
        params = [*self.center, 0.0, 0.0, 0.0, self.radius, self.angular_velocity, self.phase]
        return fm.CIRCLE if self.kind == "circle" else fm.LOOP, np.array(params, float)


class CircleFormation(_Periodic):
    kind: Literal["circle"] = "circle"
    center: Vec3 = Field((0.0, 0.0, -5.0), description="m; the circle is horizontal")
    angular_velocity: float = Field(0.3, description="Omega, rad/s, non-zero; R_f turns with it")
    phase: float = Field(0.0, description="rad")


class LoopFormation(_Periodic):
    kind: Literal["loop"] = "loop"
    center: Vec3 = Field((0.0, 0.0, -10.0), description="m; the loop is in the x-z plane")
    angular_velocity: float = Field(
        2.0, description="Omega, rad/s; radius Omega^2 > g keeps the thrust positive at the top"
    )
    phase: float = Field(0.0, description="rad; 0 starts at the bottom")


#: Slowest horizontal speed a route may have anywhere (m/s): R_f yaws with the horizontal
#: velocity, so the heading is undefined where it vanishes (path.py).
PATH_MIN_SPEED = 0.05


class PathFormation(_Formation):
    """A route through waypoints: rho_f a C^6 spline, R_f yawing with the velocity (path.py)."""

    kind: Literal["path"] = "path"
    waypoints: list[Vec3] = Field(
        ..., min_length=2, max_length=1000, description="m, NED; the frame centre passes each"
    )
    times: list[float] | None = Field(
        None,
        description="s, increasing from 0: one per waypoint (closed: one more, back at the "
        "first); or give speed",
    )
    speed: float | None = Field(
        None, gt=0, description="cruise speed, m/s: the times then follow the chord lengths"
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
        return self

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
    K_omega: Vec3 | Mat3 = Field((1.0, 1.0, 1.0), description="K_omega, N m s, SPD (or diag)")
    k: Vec3 = Field((0.9, 1.0, 1.1), description="(k1, k2, k3), N m, positive and distinct")

    @field_validator("K_omega")
    @classmethod
    def _k_omega(cls, v: object) -> object:
        _matrix(v, "K_omega")
        return v

    @field_validator("k")
    @classmethod
    def _k(cls, v: Vec3) -> Vec3:
        _check_k(v)
        return v


class IntegratorSpec(_Model):
    method: Literal["rk4", "dop853"] = Field(
        "dop853", description="rk4: fixed-step Lie-group RK4 (RKMK4); dop853: adaptive"
    )
    dt: float = Field(0.002, gt=0, le=0.1, description="rk4 step, s (reduced to divide output_dt)")
    rtol: float = Field(1e-8, gt=0, lt=1, description="dop853 relative tolerance")
    atol: float = Field(1e-10, gt=0, lt=1, description="dop853 absolute tolerance")


class MetricsSpec(_Model):
    formation_tolerance: float = Field(
        0.05, gt=0, description="m; 'formed' when max_ij |p_e,i - p_e,j| stays below it"
    )
    tracking_tolerance: float = Field(
        0.05, gt=0, description="m; 'tracking' when max_i |p_e,i| stays below it"
    )


Edge = tuple[int, int]


class Scenario(_Model):
    """A complete, validated description of one run."""

    name: str = Field(..., min_length=1)
    description: str | None = None
    gravity: float = Field(9.81, gt=0, le=100, description="g, m/s^2 (NED: +g e3 is down)")
    uavs: list[Uav] = Field(..., min_length=1, max_length=20000)
    position_edges: list[Edge] = Field(default_factory=list, description="a_ij = 1, 0-based")
    velocity_edges: list[Edge] | None = Field(
        None, description="b_ij = 1, 0-based; null means the same as position_edges"
    )
    formation: FormationSpec = LineFormation()
    controller: ControllerSpec = ControllerSpec()
    duration: float = Field(30.0, gt=0, le=1e5, description="s")
    output_dt: float = Field(0.01, gt=0, description="sampling interval of the results, s")
    integrator: IntegratorSpec = IntegratorSpec()
    metrics: MetricsSpec = MetricsSpec()

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        n = len(self.uavs)
        for field in ("position_edges", "velocity_edges"):
            for idx, (i, j) in enumerate(getattr(self, field) or []):
                for node in (i, j):
                    if not 0 <= node < n:
                        raise ValueError(
                            f"{field}[{idx}] = [{i}, {j}]: UAV {node} does not exist "
                            f"(indices are 0-based, there are {n} UAVs)"
                        )
                if i == j:
                    raise ValueError(f"{field}[{idx}] = [{i}, {j}]: self-loop (i == j)")
        if self.output_dt > self.duration:
            raise ValueError(f"output_dt = {self.output_dt} s is longer than duration")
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
        f, c = self.formation, self.controller
        h = f.heading
        per = [u.controller or UavController() for u in self.uavs]
        gp = Graph.from_edges(self.n, self.position_edges)
        gv = Graph.from_edges(self.n, self.effective_velocity_edges)
        pe = c.sigma_position_edge or c.sigma
        ve = c.sigma_velocity_edge or c.sigma
        inertia = np.array([_matrix(u.inertia, "inertia") for u in self.uavs])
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
            alpha=np.array([u.alpha for u in self.uavs], dtype=float),
            beta=np.array([u.beta for u in self.uavs], dtype=float),
            sigma_p=_sigma_arrays([o.sigma_position or c.sigma_position or c.sigma for o in per]),
            sigma_v=_sigma_arrays([o.sigma_velocity or c.sigma_velocity or c.sigma for o in per]),
            position_edges=np.ascontiguousarray(gp.edges.reshape(-1, 2), dtype=np.int64),
            sigma_pe=_sigma_arrays([pe] * len(gp.edges)),
            velocity_edges=np.ascontiguousarray(gv.edges.reshape(-1, 2), dtype=np.int64),
            sigma_ve=_sigma_arrays([ve] * len(gv.edges)),
            K_omega=np.array([_matrix(o.K_omega or c.K_omega, "K_omega") for o in per]),
            k=np.array([o.k or c.k for o in per], dtype=float).reshape(-1, 3),
        )

    def initial_state(self, model: Model | None = None) -> State:
        """The state at t = 0; missing initial entries are taken from the reference."""
        model = self.model() if model is None else model
        _, ref = closed_loop.reference_at(model, 0.0)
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
        return cls.from_json(Path(path).read_text(), source=str(path))

    @classmethod
    def from_json(cls, text: str, source: str = "scenario") -> Scenario:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(f"{source}: not valid JSON: {exc}") from exc
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise ScenarioError(format_errors(exc, source)) from exc

    def to_json(self) -> str:
        return self.model_dump_json(indent=2, exclude_none=True)


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names each bad field and the reason."""


def format_errors(exc: ValidationError, source: str = "scenario") -> str:
    lines = [f"{source}: invalid scenario"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not str(p).startswith("function-"))
        msg = err["msg"].removeprefix("Value error, ")
        lines.append(f"  {loc or '(top level)'}: {msg}")
    return "\n".join(lines)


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
    speed = fpath.horizontal_speed(s.formation.motion()[1], times)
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
    return closed_loop.reference_extrema(scenario.model(), reference_sample_times(scenario))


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
            f"formation: the reference thrust of UAV {i} drops to {thrust:.3g}"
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
        raise ValueError(
            f"formation.heading: the reference attitude of UAV {i} is singular: {hint}"
        )
