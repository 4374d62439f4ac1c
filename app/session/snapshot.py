"""What the render layer needs from one instant of the simulation, as plain arrays (pure).

The sim thread builds a Snapshot; the scene, plots and status readouts only ever see these,
never the Simulation, so rendering holds no simulation logic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_playground import Scenario, State

Array = np.ndarray


def attitude_error_angle(R_tilde: Array) -> Array:
    """The rotation angle of R~ (radians): arccos((tr R~ - 1)/2), no Euler angles."""
    tr = np.trace(R_tilde, axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def formation_disagreement(p_e: Array) -> float:
    """max_ij |p_e,i - p_e,j|: zero exactly when the UAVs are in formation (whatever the
    common offset from the references). All pairs for small n; for large n only the vertices of
    the convex hull, O(n log n)."""
    return float(formation_disagreements(np.asarray(p_e)[None])[0])


def formation_disagreements(p_e: Array) -> Array:
    """:func:`formation_disagreement` of each sample of ``p_e`` (T, n, 3) (the pairs of all
    samples in one array operation for small n)."""
    samples, n = p_e.shape[:2]
    if n < 2:
        return np.zeros(samples)
    if n <= 300:
        d = p_e[:, :, None, :] - p_e[:, None, :, :]
        return np.sqrt((d * d).sum(-1).max(axis=(1, 2)))
    # exact: the diameter is between two vertices of the convex hull (metrics.diameter)
    from formation_playground.results.metrics import diameter

    return np.array([diameter(p) for p in p_e])


@dataclass(frozen=True)
class Snapshot:
    t: float
    position: Array  # (n, 3) NED
    attitude: Array  # (n, 3, 3) body -> inertial
    reference_position: Array  # (n, 3)
    reference_attitude: Array  # (n, 3, 3)
    formation_position: Array  # (3,)
    formation_attitude: Array  # (3, 3)
    thrust: Array  # (n,) N
    mass: Array  # (n,)
    p_e: Array  # (n, 3)
    attitude_error: Array  # (n,) rad
    position_edges: Array  # (E, 2)
    velocity_edges: Array  # (E', 2)
    gravity: float
    # links other than ideal (links.py): the pairs, their state (closed_loop.LIVE, STALE,
    # DROPPED) and whether the live graphs are connected; None for ideal links
    link_pairs: Array | None = None
    link_states: Array | None = None
    graph_connected: bool | None = None

    @property
    def n(self) -> int:
        return len(self.position)

    @property
    def thrust_vector(self) -> Array:
        """The thrust force direction -R e3 (up in NED is -z), scaled by f / (m g)."""
        scale = self.thrust / (self.mass * self.gravity)
        return -self.attitude[:, :, 2] * scale[:, None]


@dataclass(frozen=True)
class _Fixed:
    """What a snapshot takes from the scenario rather than the state (built once per
    scenario: at n = 1000 the edge lists alone took 0.2 ms a frame)."""

    scenario: Scenario
    mass: Array
    position_edges: Array
    velocity_edges: Array


_fixed: dict[int, _Fixed] = {}


def _fixed_parts(scenario: Scenario) -> _Fixed:
    fixed = _fixed.get(id(scenario))
    if fixed is None or fixed.scenario is not scenario:
        fixed = _Fixed(
            scenario,
            np.array([u.mass for u in scenario.uavs], dtype=float),
            np.array(scenario.position_edges, dtype=int).reshape(-1, 2),
            np.array(scenario.effective_velocity_edges, dtype=int).reshape(-1, 2),
        )
        for a in (fixed.mass, fixed.position_edges, fixed.velocity_edges):
            a.flags.writeable = False  # shared by every snapshot of the scenario
        if len(_fixed) > 256:  # scenarios come and go with edits: keep the recent ones
            _fixed.clear()
        _fixed[id(scenario)] = fixed
    return fixed


def links_of(sim: object) -> tuple[Array, Array, bool] | None:
    """(pairs, states, live graph connected) of a Simulation with links other than ideal."""
    if getattr(sim, "network", None) is None:
        return None
    pairs, states = sim.link_states()  # type: ignore[attr-defined]
    return pairs, states, sim.live_graph_connected()  # type: ignore[attr-defined]


def build(
    scenario: Scenario,
    state: State,
    evaluation: object,
    links: tuple[Array, Array, bool] | None = None,
) -> Snapshot:
    """A Snapshot from the core's public state and evaluation (state arrays are copied);
    ``links`` from :func:`links_of`."""
    fixed = _fixed_parts(scenario)
    ev = evaluation
    c, ref, frame = ev.control, ev.reference, ev.frame  # type: ignore[attr-defined]
    return Snapshot(
        t=float(state.t),
        position=np.array(state.position, dtype=float),
        attitude=np.array(state.attitude, dtype=float),
        reference_position=np.array(ref.position, dtype=float),
        reference_attitude=np.array(ref.attitude, dtype=float),
        formation_position=np.array(frame.position[0], dtype=float),
        formation_attitude=np.array(frame.rotation[0], dtype=float),
        thrust=np.array(c.thrust, dtype=float),
        mass=fixed.mass,
        p_e=np.array(c.p_e, dtype=float),
        attitude_error=attitude_error_angle(np.asarray(c.attitude_error)),
        position_edges=fixed.position_edges,
        velocity_edges=fixed.velocity_edges,
        gravity=float(scenario.gravity),
        link_pairs=None if links is None else np.array(links[0], dtype=int),
        link_states=None if links is None else np.array(links[1], dtype=int),
        graph_connected=None if links is None else bool(links[2]),
    )
