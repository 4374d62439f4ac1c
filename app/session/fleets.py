"""The fleets of a session: each one Simulation with its title, colour and drawing offset.

A session steps one or more fleets on one clock. In compare mode every fleet starts from the
same scenario (the same initial state, graph and reference) and differs only in its gains
α_i, β_i of (14); each is drawn at its own offset so that the fleets never overlap.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_playground import Certificate, GainChange, Scenario, Simulation

from .edits import Draft
from .history import PlotHistory
from .provenance import edited_name
from .recent_run import RecentRun
from .validation import CertificateCache, Edit, Request

#: RGB of the compare-mode fleets, in order (also their plot colours).
FLEET_COLORS = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189))


@dataclass(frozen=True)
class FleetSpec:
    """How one fleet of a comparison is set up and drawn."""

    #: The fleet's name (the scene, the Fleet dropdown, the guarantee panel, the legends); a
    #: spec that sets the gains compares gains, and fleet_title adds the fleet's gains to it.
    title: str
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
    FleetSpec("non-social", 3.0, 3.0, FLEET_COLORS[0], (0.0, -2.0, -0.8)),
    FleetSpec("social", 1.0 / 3.0, 1.0 / 3.0, FLEET_COLORS[1], (0.0, 2.0, 0.8)),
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


def fleet_title(spec: FleetSpec, scenario: Scenario | None = None) -> str:
    """The name of a fleet flying ``scenario``: the spec's title and, for a spec that sets the
    gains, the scenario's α and β, e.g. "social: α = β = 1/3" (``scenario`` None: the gains the
    spec starts the fleet with). Every place that names a fleet by its gains calls this with
    the fleet's current scenario, so a title never states gains the fleet no longer flies."""
    if spec.alpha is None and spec.beta is None:
        return spec.title
    if scenario is None:
        if spec.alpha is None or spec.beta is None:
            return spec.title
        alphas, betas = [spec.alpha], [spec.beta]
    else:
        alphas, betas = [u.alpha for u in scenario.uavs], [u.beta for u in scenario.uavs]
    return f"{spec.title}: {gains_text(alphas, betas)}"


def gains_text(alphas: Sequence[float], betas: Sequence[float]) -> str:
    """α and β of a fleet's UAVs in words: "α = β = 1/3", "α = 1.5, β = 2", or their means
    ("mean α = 1.2, β = 1") when the UAVs' values differ."""
    alpha, beta = float(np.mean(alphas)), float(np.mean(betas))
    mean = "mean " if len(set(alphas)) > 1 or len(set(betas)) > 1 else ""
    if not mean and _number(alpha) == _number(beta):
        return f"α = β = {_number(alpha)}"
    return f"{mean}α = {_number(alpha)}, β = {_number(beta)}"


def _number(x: float) -> str:
    """A gain as a person writes it: 3, 1.5, 0.1, and 1/3 (the paper's social gain) rather
    than 0.333, which it is not."""
    text = f"{x:.3g}"
    if x > 0 and float(text) != x:
        inverse = 1.0 / x
        if abs(inverse - round(inverse)) < 1e-9:
            return f"1/{round(inverse)}"
    return text


def mean_gains(scenario: Scenario) -> tuple[float, float]:
    """The fleet's (α, β): the common values, or the means when the UAVs differ."""
    return (
        float(np.mean([u.alpha for u in scenario.uavs])),
        float(np.mean([u.beta for u in scenario.uavs])),
    )


@dataclass
class Fleet:
    """One fleet: its simulation (the truth of its settings, stepped on the session's thread
    only), what tabs read of it, and the edits on their way through the validation worker.

    ``scenario`` and ``certificate`` are the simulation's, published for any thread under the
    store's lock; so are the bookkeeping fields below it, which let an edit validated off the
    simulation's thread land on top of the gain changes made meanwhile."""

    spec: FleetSpec
    sim: Simulation
    #: The scenario as loaded (a preset, a file, a lesson step's preset), before any edit: an
    #: export of a fleet that no longer runs it says so (provenance.py).
    origin: Scenario
    scenario: Scenario
    #: ``origin`` as this fleet flies it unedited (with its spec's gains and links): the
    #: Preset dropdown marks the settings edited once ``scenario`` differs from it.
    baseline: Scenario
    certificate: Certificate
    history: PlotHistory
    recent: RecentRun
    diverged: str | None = None
    held: tuple[int, np.ndarray] | None = None
    #: Gain changes the simulation has applied (each counts one).
    gains: int = 0
    #: Numbers the edits (and loads) in the order they were asked for.
    version: int = 0
    #: Edits not yet accepted, with their numbers: a new request holds them all.
    edits: list[tuple[int, Edit]] = field(default_factory=list)
    #: A load (a preset, a lesson step) not yet accepted: the base of the requests after it,
    #: and the scenario it was made from.
    loading: Draft | None = None
    loading_origin: Scenario | None = None
    #: The request in the worker (the latest submitted), None when all are answered.
    in_flight: Request | None = None
    #: The gain changes applied since ``in_flight``'s base was read, numbered as ``gains``:
    #: applied again on top of its scenario when it is accepted.
    gain_log: list[tuple[int, GainChange]] = field(default_factory=list)

    @classmethod
    def start(
        cls, spec: FleetSpec, scenario: Scenario, origin: Scenario, dt: float, window: int
    ) -> Fleet:
        return cls(
            spec=spec,
            sim=Simulation(scenario, dt=dt),
            origin=origin,
            scenario=scenario,
            baseline=scenario,
            certificate=CertificateCache().certify(scenario),
            history=PlotHistory(scenario.n, window),
            recent=RecentRun(scenario.n),
        )


class Fleets:
    """The fleets of a session and the lock under which other threads read them.

    The simulation thread owns each fleet's ``sim``; every other field that another thread
    reads or writes is read or written under :attr:`lock`."""

    def __init__(self, fleets: list[Fleet]) -> None:
        self._fleets = fleets
        self.lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._fleets)

    def __getitem__(self, k: int) -> Fleet:
        return self._fleets[k]

    def __iter__(self) -> Iterator[Fleet]:
        return iter(self._fleets)

    def targets(self, fleet: int | None) -> range:
        """The fleets a request is for (None: every fleet)."""
        if fleet is None:
            return range(len(self._fleets))
        if not 0 <= fleet < len(self._fleets):
            raise ValueError(f"fleet must be in [0, {len(self._fleets) - 1}], not {fleet}")
        return range(fleet, fleet + 1)

    # ---- any thread --------------------------------------------------------------------------
    def scenario(self, k: int) -> Scenario:
        with self.lock:
            return self._fleets[k].scenario

    def certificate(self, k: int) -> Certificate:
        with self.lock:
            return self._fleets[k].certificate

    def preset_name(self) -> str:
        """What the Preset dropdown says: the name of the scenario the fleets were loaded as
        (a preset, a file), marked edited while any fleet's settings differ from it as that
        fleet flies it unedited (the comparison of whole scenarios: gains, waypoints, graphs,
        everything)."""
        with self.lock:
            edited = any(f.scenario != f.baseline for f in self._fleets)
            name = self._fleets[0].origin.name
        return edited_name(name) if edited else name

    def draft(self, k: int) -> Draft:
        """Fleet ``k``'s settings as they will be once its edits are accepted (plain data)."""
        with self.lock:
            request = self._request(self._fleets[k])
        return request.draft()

    def request(
        self,
        k: int,
        edit: Edit | None = None,
        load: Draft | None = None,
        origin: Scenario | None = None,
    ) -> Request:
        """Number a new edit of fleet ``k`` (or a load of ``origin`` as the draft ``load``,
        which replaces the edits before it) and return the request that holds it, to submit
        to the worker."""
        with self.lock:
            f = self._fleets[k]
            f.version += 1
            if load is not None:
                f.loading, f.loading_origin, f.edits = load, origin, []
            if edit is not None:
                f.edits.append((f.version, edit))
            f.in_flight = self._request(f)
            return f.in_flight

    @staticmethod
    def _request(f: Fleet) -> Request:
        edits = tuple(e for _, e in f.edits)
        if f.loading is None:
            return Request(f.scenario, edits, f.version, f.gains)
        return Request(f.loading, edits, f.version, f.gains, reset=True, origin=f.loading_origin)

    # ---- the simulation thread ---------------------------------------------------------------
    def publish(self, f: Fleet, certificate: Certificate | None = None) -> None:
        """Make the simulation's scenario (and a certificate) the one other threads read."""
        with self.lock:
            f.scenario = f.sim.scenario
            if certificate is not None:
                f.certificate = certificate

    def gains_applied(self, f: Fleet, change: GainChange) -> None:
        """Count a gain change the simulation has just applied, and publish it."""
        with self.lock:
            f.gains += 1
            if f.in_flight is not None:
                f.gain_log.append((f.gains, change))
            f.scenario = f.sim.scenario

    def made_since(self, f: Fleet, request: Request) -> list[GainChange]:
        """The gain changes applied after ``request``'s base was read: to apply again on top of
        its scenario when it is accepted."""
        with self.lock:
            return [change for n, change in f.gain_log if n > request.gains]

    def answered(
        self,
        f: Fleet,
        request: Request,
        certificate: Certificate | None = None,
        baseline: Scenario | None = None,
    ) -> None:
        """``request`` is accepted (the simulation runs its scenario now: it and
        ``certificate`` are published with the same lock, and so is the ``baseline`` of a
        load) or refused: its edits are done with."""
        with self.lock:
            f.edits = [(v, e) for v, e in f.edits if v > request.version]
            if request.reset and f.loading is request.base:
                f.loading = f.loading_origin = None
            if certificate is not None and request.origin is not None:
                f.origin = request.origin
                f.baseline = baseline if baseline is not None else request.origin
            if f.in_flight is request:
                f.in_flight = None
            base = f.in_flight.gains if f.in_flight is not None else f.gains
            f.gain_log = [(n, c) for n, c in f.gain_log if n > base]
            if certificate is not None:
                f.scenario, f.certificate = f.sim.scenario, certificate
