"""A fleet: one Simulation with its draft, its title, colour and drawing offset.

A session steps one or more fleets on one clock. In compare mode every fleet starts from the
same scenario (the same initial state, graph and reference) and differs only in its gains
α_i, β_i of (14); each is drawn at its own offset so that the fleets never overlap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_playground import Certificate, GainChange, Scenario, Simulation

from .edits import Draft
from .history import PlotHistory
from .recent_run import RecentRun
from .validation import CertificateCache

#: RGB of the compare-mode fleets, in order (also their plot colours).
FLEET_COLORS = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189))


@dataclass(frozen=True)
class FleetSpec:
    """How one fleet of a comparison is set up and drawn."""

    title: str  # shown in the scene above the fleet and in the plot legends
    alpha: float | None = None  # α_i = β_i set on every UAV (None: keep the scenario's)
    beta: float | None = None
    color: tuple[int, int, int] = FLEET_COLORS[0]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # drawing offset, m (NED)
    #: the fleet's communication section as (key, value) pairs (None: keep the scenario's;
    #: () : ideal links)
    communication: tuple[tuple[str, Any], ...] | None = None


#: The lesson's comparison (the paper's section 7): non-social above and behind, social below
#: and in front of the broadside camera (NED: -z is up). The offsets differ in y and z, so the
#: fleets stay apart on screen seen from the side (z apart) and from above (y apart: the
#: diagonal formation lines are then 2.8 m apart).
COMPARE_FLEETS = (
    FleetSpec("non-social: α = β = 3", 3.0, 3.0, FLEET_COLORS[0], (0.0, -2.0, -0.8)),
    FleetSpec("social: α = β = 1/3", 1.0 / 3.0, 1.0 / 3.0, FLEET_COLORS[1], (0.0, 2.0, 0.8)),
)
SINGLE_FLEET = FleetSpec("")
#: Remark 16 side by side (``serve --compare-links``): the paper's social run with ideal links
#: and with positions only, velocities from the observer.
LINKS_COMPARE_FLEETS = (
    FleetSpec("ideal links (exact controller)", None, None, FLEET_COLORS[0], (0.0, -2.0, -0.8),
              communication=()),
    FleetSpec("positions only + observer (Remark 16)", None, None, FLEET_COLORS[2],
              (0.0, 2.0, 0.8), communication=(("messages", "position"),)),
)  # fmt: skip


def compare_fleets(compare: bool | str) -> tuple[FleetSpec, ...] | None:
    """The fleets of a compare mode (``serve --compare``: True; ``--compare-links``: "links");
    None for one fleet."""
    return LINKS_COMPARE_FLEETS if compare == "links" else COMPARE_FLEETS if compare else None


def with_communication(draft: Draft, communication: tuple[tuple[str, Any], ...]) -> Draft:
    """The draft with that communication section (empty: ideal links, no section); links
    other than ideal need the rk4 integrator."""
    out = dict(draft)
    section = dict(communication)
    out["communication"] = section or None
    if section and not (section.get("messages", "state") == "state" and not section.get("rate")):
        out["integrator"] = {**draft["integrator"], "method": "rk4"}
    return out


def with_gains(draft: Draft, alpha: float | None, beta: float | None) -> Draft:
    """The draft with α_i = alpha and β_i = beta on every UAV (None leaves a gain alone)."""
    return GainChange(alpha=alpha, beta=beta).apply_to_data(draft)


def uniform_gain(draft: Draft, name: str) -> float:
    """The fleet's α or β: the common value, or the mean when the UAVs differ."""
    return float(np.mean([u[name] for u in draft["uavs"]]))


@dataclass
class Fleet:
    """The live state of one fleet; owned and mutated by the session's sim thread only
    (the draft, scenario and certificate are read under the session's lock)."""

    spec: FleetSpec
    sim: Simulation
    draft: Draft
    scenario: Scenario
    certificate: Certificate
    history: PlotHistory
    recent: RecentRun
    diverged: str | None = None
    held: tuple[int, np.ndarray] | None = None
    # Draft versions: every edit numbers the draft; the worker validates drafts up to
    # ``submitted``; ``applied`` is the last one the sim took. Gain changes go to the sim
    # directly, so those newer than an accepted draft are applied again on top of it.
    version: int = 0
    submitted: int = 0
    applied: int = 0
    gain_log: list[tuple[int, GainChange]] = field(default_factory=list)

    @classmethod
    def start(cls, spec: FleetSpec, scenario: Scenario, dt: float, window: int) -> Fleet:
        return cls(
            spec=spec,
            sim=Simulation(scenario, dt=dt),
            draft=scenario.model_dump(mode="json"),
            scenario=scenario,
            certificate=CertificateCache().certify(scenario),
            history=PlotHistory(scenario.n, window),
            recent=RecentRun(scenario.n),
        )
