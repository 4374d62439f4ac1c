"""Pure edits of a scenario *draft* (the plain dict of ``Scenario.model_dump(mode="json")``).

The GUI never builds a Scenario itself: each control maps to one of these functions, the
session applies it to its draft under a lock, and a worker validates the draft through the
core's pydantic models. Every function returns a new dict and leaves its input untouched.
"""

from __future__ import annotations

import copy
import math
from typing import Any

from pydantic import ValidationError

from formation_playground import GainChange
from formation_playground.errors import format_errors
from formation_playground.scenario.graph import TOPOLOGIES, topology

Draft = dict[str, Any]
Edge = tuple[int, int]

#: The GUI offers one checkbox per possible edge only up to this many UAVs (n(n-1)/2 each).
MAX_UAVS_WITH_EDGE_CHECKBOXES = 8
#: UAV count range offered by the GUI (1000 UAVs live, ring or chain graphs).
MIN_UAVS, MAX_UAVS = 1, 1000
#: Most edges one graph may have in the playground: the complete graph of 200 UAVs. Every
#: edge costs the controller (14) a term per step and the scene a segment per frame; the
#: complete graph of 1000 UAVs (499 500 edges) would stall the simulation.
MAX_EDGES = 200 * 199 // 2


def _finite(value: object, what: str) -> float:
    """A GUI number as a float; a NaN, an infinity or a non-number is refused here, naming it
    (the models refuse them too; this keeps a bad value out of the draft altogether)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} = {value!r:.40}: not a number")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{what} = {x}: not a finite number")
    return x


def _copy(draft: Draft) -> Draft:
    return copy.deepcopy(draft)


def n_uavs(draft: Draft) -> int:
    return len(draft["uavs"])


def position_edges(draft: Draft) -> list[Edge]:
    return _normalise(draft.get("position_edges") or [])


def velocity_edges(draft: Draft) -> list[Edge]:
    """The effective velocity edges: a null ``velocity_edges`` means "same as positions"."""
    v = draft.get("velocity_edges")
    return position_edges(draft) if v is None else _normalise(v)


def _normalise(edges: list) -> list[Edge]:
    return sorted({(min(int(i), int(j)), max(int(i), int(j))) for i, j in edges})


def _graph_key(graph: str) -> str:
    if graph not in ("position", "velocity"):
        raise ValueError(f"graph must be 'position' or 'velocity', not {graph!r}")
    return f"{graph}_edges"


def _check_edge_count(count: int, n: int, what: str) -> None:
    if count > MAX_EDGES:
        raise ValueError(
            f"{what}: {count} edges for {n} UAVs; the playground allows at most "
            f"{MAX_EDGES} per graph (choose ring, chain or star for a large fleet)"
        )


def _with_edges(draft: Draft, graph: str, edges: list[Edge]) -> Draft:
    _check_edge_count(len(edges), n_uavs(draft), f"{graph} graph")
    out = _copy(draft)
    if graph == "position" and out.get("velocity_edges") is None:
        # Keep the velocity graph where it was: editing A must not silently edit B.
        out["velocity_edges"] = [list(e) for e in position_edges(draft)]
    out[_graph_key(graph)] = [list(e) for e in _normalise(edges)]
    return out


def set_edge(draft: Draft, graph: str, i: int, j: int, present: bool) -> Draft:
    """Add or remove the undirected edge (i, j) of the position or velocity graph."""
    edges = set(position_edges(draft) if graph == "position" else velocity_edges(draft))
    e = (min(i, j), max(i, j))
    if present:
        edges.add(e)
    else:
        edges.discard(e)
    return _with_edges(draft, graph, sorted(edges))


def set_topology(draft: Draft, graph: str, kind: str) -> Draft:
    """Replace one graph ("position", "velocity") or both ("both") by a standard topology."""
    if kind not in TOPOLOGIES:
        raise ValueError(f"unknown topology {kind!r}")
    n = n_uavs(draft)
    _check_edge_count(_edge_count(kind, n), n, f"{kind} graph")
    edges = topology(kind, n)
    if graph == "both":
        out = _copy(draft)
        out["position_edges"] = [list(e) for e in edges]
        out["velocity_edges"] = None
        return out
    return _with_edges(draft, graph, edges)


def _edge_count(kind: str, n: int) -> int:
    """Edges of a standard topology of n UAVs, without building it (the complete graph of
    1000 UAVs has half a million)."""
    counts = {"chain": max(0, n - 1), "ring": n if n > 2 else max(0, n - 1),
              "star": max(0, n - 1), "complete": n * (n - 1) // 2, "none": 0}  # fmt: skip
    return counts[kind] if kind in counts else len(topology(kind, n))


def detect_topology(edges: list[Edge], n: int) -> str | None:
    """The standard topology these edges form, or None (only topologies with as many edges
    as ``edges`` are built and compared)."""
    current = _normalise(edges)
    for kind in TOPOLOGIES:
        if _edge_count(kind, n) == len(current) and _normalise(topology(kind, n)) == current:
            return kind
    return None


def set_uav_field(draft: Draft, uav: int | None, field: str, value: float) -> Draft:
    """Set ``alpha``, ``beta`` or ``mass`` of one UAV (``uav=None``: of every UAV)."""
    if field in ("alpha", "beta"):
        return gain_change(uav=uav, **{field: value}).apply_to_data(draft)
    if field != "mass":
        raise ValueError(f"not a per-UAV field: {field!r}")
    x = _finite(value, field)
    out = _copy(draft)
    if uav is not None and not 0 <= uav < n_uavs(out):
        raise ValueError(f"no UAV {uav + 1} (there are {n_uavs(out)})")
    for i in range(n_uavs(out)) if uav is None else [uav]:
        out["uavs"][i]["mass"] = x
    return out


def gain_change(**fields: Any) -> GainChange:
    """A GainChange from plain values (a draft edit's); a bad value is a ValueError naming
    the field."""
    for name, value in fields.items():
        if name != "uav" and value is not None:
            if isinstance(value, tuple):
                for j, x in enumerate(value):
                    _finite(x, f"{name}{j + 1}")
            elif not isinstance(value, dict):
                _finite(value, name)
    try:
        return GainChange.model_validate(fields)
    except ValidationError as exc:
        raise ValueError(format_errors(exc, "settings", what="gain")) from exc


def set_k(draft: Draft, k: tuple[float, float, float]) -> Draft:
    """The attitude gains (k1, k2, k3) of (20) for every UAV (per-UAV overrides are cleared)."""
    return gain_change(k=tuple(k)).apply_to_data(draft)


def set_k_omega(draft: Draft, value: float) -> Draft:
    """K_omega = value * I for every UAV (per-UAV overrides are cleared)."""
    x = _finite(value, "K_omega")
    return gain_change(K_omega=(x, x, x)).apply_to_data(draft)


def sigma_change(kind: str, k0: float, kinf: float) -> GainChange:
    """One sigma for every term of (14): bounded (k0, kinf) or linear (k0)."""
    if kind == "bounded":
        sigma: dict[str, Any] = {
            "kind": "bounded", "k0": _finite(k0, "sigma k0"), "kinf": _finite(kinf, "sigma kinf")
        }  # fmt: skip
    elif kind == "linear":
        sigma = {"kind": "linear", "k0": _finite(k0, "sigma k0")}
    else:
        raise ValueError(f"sigma kind must be 'bounded' or 'linear', not {kind!r}")
    return gain_change(sigma=sigma)


def set_sigma(draft: Draft, kind: str, k0: float, kinf: float) -> Draft:
    """One sigma for every term of (14) (per-term and per-UAV overrides are cleared)."""
    return sigma_change(kind, k0, kinf).apply_to_data(draft)


def resize(draft: Draft, n: int) -> Draft:
    """``n`` UAVs: drop the last ones or append copies of the last UAV, continuing its shape
    pattern; graphs that were a standard topology stay that topology, others lose the edges
    to removed UAVs and link new UAVs in a chain."""
    if not MIN_UAVS <= n <= MAX_UAVS:
        raise ValueError(f"UAV count must be in [{MIN_UAVS}, {MAX_UAVS}]")
    old = n_uavs(draft)
    out = _copy(draft)
    uavs = out["uavs"][:n]
    while len(uavs) < n:
        last = uavs[-1]
        step = [1.0, 1.0, 0.0]
        if len(uavs) >= 2:
            step = [b - a for a, b in zip(uavs[-2]["shape"], last["shape"], strict=True)]
            if max(abs(s) for s in step) < 1e-9:
                step = [1.0, 1.0, 0.0]
        new = _copy(last)
        new["shape"] = [s + d for s, d in zip(last["shape"], step, strict=True)]
        new["initial"] = None
        new["label"] = None
        uavs.append(new)
    out["uavs"] = uavs
    for key, edges in (("position_edges", position_edges(draft)), ("velocity_edges", None)):
        if key == "velocity_edges":
            if draft.get("velocity_edges") is None:
                out[key] = None
                continue
            edges = velocity_edges(draft)
        kind = detect_topology(edges, old)
        if kind is not None:
            _check_edge_count(_edge_count(kind, n), n, f"{kind} graph")
            new_edges = topology(kind, n)
        else:
            new_edges = [e for e in edges if max(e) < n]
            new_edges += [(i - 1, i) for i in range(old, n)]
        out[key] = [list(e) for e in _normalise(new_edges)]
    return out


#: The GUI edits up to this many waypoints of a route (formation kind "path").
MAX_WAYPOINTS = 16


def _route(draft: Draft) -> dict[str, Any]:
    formation = draft.get("formation") or {}
    if formation.get("kind") != "path":
        raise ValueError("the formation is not a route (formation kind 'path')")
    return formation


def set_waypoint(draft: Draft, k: int, position: tuple[float, float, float]) -> Draft:
    """Move waypoint k of the route to ``position`` (m, NED)."""
    waypoints = _route(draft)["waypoints"]
    if not 0 <= k < len(waypoints):
        raise ValueError(f"the route has no waypoint {k} (it has {len(waypoints)})")
    out = _copy(draft)
    out["formation"]["waypoints"][k] = [_finite(x, f"waypoints[{k}]") for x in position]
    return out


def set_route_speed(draft: Draft, speed: float) -> Draft:
    """Fly the route at a cruise ``speed`` (m/s): its times then follow the chord lengths."""
    _route(draft)
    out = _copy(draft)
    out["formation"]["speed"] = _finite(speed, "speed")
    out["formation"]["times"] = None
    return out
