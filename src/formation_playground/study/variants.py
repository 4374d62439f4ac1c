"""Scenario variants: the same run with other gains, another graph or another σ.

Each ``set_*`` function edits a scenario dump (a plain dict) in place; ``derive`` applies edits
and validates once (validation checks the reference along the whole run, so it is not free).
A variant that makes no sense fails with the scenario's own field-named error.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

from ..scenario.graph import topology
from ..scenario.scenario import Scenario

Bound = float | Literal["linear"]
Data = dict[str, Any]
Edit = Callable[[Data], None]


def derive(scenario: Scenario, *edits: Edit, name: str | None = None) -> Scenario:
    """A new validated Scenario: ``scenario`` with ``edits`` applied (and renamed)."""
    data = scenario.model_dump()
    for edit in edits:
        edit(data)
    if name is not None:
        data["name"] = name[:200]
    return Scenario.from_data(data, source=name or scenario.name)  # ScenarioError, clean


def set_gains(
    alpha: float | None = None, beta: float | None = None, scale: float | None = None
) -> Edit:
    """Set every α_i and/or β_i, then multiply both by ``scale`` (α and β scaled together)."""

    def edit(data: Data) -> None:
        for u in data["uavs"]:
            if alpha is not None:
                u["alpha"] = alpha
            if beta is not None:
                u["beta"] = beta
            if scale is not None:
                u["alpha"] *= scale
                u["beta"] *= scale

    return edit


def set_topology(kind: str) -> Edit:
    """The same graph ``kind`` (chain, ring, star, complete, none) for positions and velocities."""

    def edit(data: Data) -> None:
        data["position_edges"] = topology(kind, len(data["uavs"]))
        data["velocity_edges"] = None

    return edit


def set_sigma(bound: Bound) -> Edit:
    """Every σ of (14) replaced by one: bounded by ``bound`` (m/s^2), or linear (unbounded).

    The slope at zero k0 is kept from the scenario's default σ, so the linear variant has the
    same linearisation as the saturated one and differs only far from the reference: this is
    the paper's comparison. Per-term and per-UAV σ overrides are removed.
    """

    def edit(data: Data) -> None:
        c = data["controller"]
        k0 = c["sigma"]["k0"]
        c["sigma"] = (
            {"kind": "linear", "k0": k0}
            if bound == "linear"
            else {"kind": "bounded", "k0": k0, "kinf": bound}
        )
        for term in (
            "sigma_position",
            "sigma_velocity",
            "sigma_position_edge",
            "sigma_velocity_edge",
        ):
            c[term] = None
        for u in data["uavs"]:
            if u.get("controller"):
                u["controller"]["sigma_position"] = None
                u["controller"]["sigma_velocity"] = None

    return edit


def set_communication(**settings: Any) -> Edit:
    """Set entries of the communication section (links.py): ``messages``, ``rate`` (Hz),
    ``delay`` (s), ``loss`` (a Bernoulli p, or a loss section), ``range`` (radius, m, or a range
    section), ``hold``, ``seed``; None leaves an entry as it is. Links other than ideal need the
    fixed-step integrator aligned with the messages, so the method becomes rk4 (its dt kept)."""

    def edit(data: Data) -> None:
        c = dict(data.get("communication") or {})
        for key, value in settings.items():
            if value is None:
                continue
            if key == "loss" and isinstance(value, int | float):
                value = {"kind": "bernoulli", "p": value}
            if key == "range" and isinstance(value, int | float):
                value = {"radius": value, "hysteresis": 0.0}
            c[key] = value
        data["communication"] = c
        ideal = c.get("messages", "state") == "state" and c.get("rate") is None
        if not ideal:
            data["integrator"] = {**data["integrator"], "method": "rk4"}

    return edit


def set_run(duration: float | None = None, output_dt: float | None = None) -> Edit:
    """Override the run length and the sampling interval (None keeps the scenario's)."""

    def edit(data: Data) -> None:
        if duration is not None:
            data["duration"] = duration
        if output_dt is not None:
            data["output_dt"] = output_dt

    return edit
