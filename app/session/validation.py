"""Turning scenario drafts into validated Scenarios and certificates, off the GUI hot path.

Validating a Scenario samples its reference (about 0.3 s) and so does ``certify``; a worker
thread does both, coalescing bursts of edits into one validation of the latest draft.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import ValidationError

from formation_playground import Certificate, Scenario, ScenarioError, certify
from formation_playground.errors import OutputTooLargeError, format_errors
from formation_playground.scenario.budget import check_stepping
from formation_playground.scenario.scenario import reference_thrust_per_mass

from .edits import Draft


def validate(draft: Draft) -> Scenario:
    """The draft as a Scenario through the core's models; ScenarioError names bad fields, or
    says that the scenario's message inbox would not fit in memory (the simulation allocates
    it whole, budget.check_stepping)."""
    try:
        scenario = Scenario.model_validate(draft)
    except ValidationError as exc:
        raise ScenarioError(format_errors(exc, "settings")) from exc
    try:
        check_stepping(scenario)
    except OutputTooLargeError as exc:
        raise ScenarioError(f"settings: {exc}") from exc
    return scenario


class CertificateCache:
    """certify() with f_r,min/m (which depends only on the reference) cached per reference."""

    def __init__(self) -> None:
        self._key: str | None = None
        self._capacity = None

    @staticmethod
    def _reference_key(s: Scenario) -> str:
        return json.dumps(
            [s.gravity, s.duration, s.formation.model_dump(mode="json"), [u.shape for u in s.uavs]]
        )

    def certify(self, scenario: Scenario) -> Certificate:
        key = self._reference_key(scenario)
        if key != self._key:
            self._capacity = reference_thrust_per_mass(scenario)[0]
            self._key = key
        return certify(scenario, capacity=self._capacity)


#: A pure edit of a draft (edits.py): the plain dict in, a new one out.
Edit = Callable[[Draft], Draft]


@dataclass(frozen=True)
class Request:
    """A draft to validate: ``base`` (a Scenario, or a plain draft) with ``edits`` applied in
    order. ``version`` numbers the newest edit (Fleets), ``gains`` counts the gain changes the
    base already holds, ``reset`` restarts the fleet from its initial state, and ``origin`` is
    the scenario a load was made from."""

    base: Scenario | Draft
    edits: tuple[Edit, ...] = ()
    version: int = 0
    gains: int = 0
    reset: bool = False
    origin: Scenario | None = None

    def draft(self) -> Draft:
        """The draft: off the GUI's and the simulation's threads (a dump of 1000 UAVs)."""
        out = self.base.model_dump(mode="json") if isinstance(self.base, Scenario) else self.base
        for edit in self.edits:
            out = edit(out)
        return out


@dataclass(frozen=True)
class Accepted:
    scenario: Scenario
    certificate: Certificate
    request: Request
    #: A load's origin as the fleet flies it unedited (None: not a load, or not known).
    baseline: Scenario | None = None


class ScenarioWorker:
    """Validates the latest request in a thread; reports Accepted, or a refusal message with
    the request.

    ``submit`` only stores the request and wakes the thread: it is safe to call from any GUI
    callback. Requests submitted while one is being validated are coalesced (the latest wins:
    it holds every edit of the ones it replaces). ``certify`` asks for the certificate of a
    scenario that is already valid (after a gain change), reported to ``on_certified``;
    requests go first. ``baseline(origin)``: a load's origin as the fleet flies it unedited,
    made here too (it may validate a scenario) and reported with the accepted load.
    """

    def __init__(
        self,
        on_accepted: Callable[[Accepted], None],
        on_rejected: Callable[[str, Request], None],
        name: str = "scenario-worker",
        on_certified: Callable[[Scenario, Certificate], None] | None = None,
        baseline: Callable[[Scenario], Scenario] = lambda origin: origin,
    ) -> None:
        self._on_accepted, self._on_rejected = on_accepted, on_rejected
        self._baseline = baseline
        self._on_certified = on_certified
        self._cond = threading.Condition()
        self._request: Request | None = None
        self._to_certify: Scenario | None = None
        self._busy = False
        self._stop = False
        self._cache = CertificateCache()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, request: Request) -> None:
        with self._cond:
            self._request = request
            self._cond.notify()

    def certify(self, scenario: Scenario) -> None:
        with self._cond:
            self._to_certify = scenario
            self._cond.notify()

    def idle(self) -> bool:
        with self._cond:
            return self._request is None and self._to_certify is None and not self._busy

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._request is None and self._to_certify is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                request, to_certify = self._request, None
                if request is None:
                    to_certify, self._to_certify = self._to_certify, None
                self._request, self._busy = None, True
            try:
                if to_certify is not None:
                    cert = self._cache.certify(to_certify)
                    if self._on_certified is not None:
                        self._report(self._on_certified, to_certify, cert)
                    continue
                assert request is not None
                scenario = validate(request.draft())
                cert = self._cache.certify(scenario)
            except (ScenarioError, ValueError, TypeError, KeyError, IndexError) as exc:
                self._report(self._on_rejected, str(exc), request)
            else:
                baseline = self._baseline_of(request.origin)
                self._report(self._on_accepted, Accepted(scenario, cert, request, baseline))
            finally:
                with self._cond:
                    self._busy = False

    def _baseline_of(self, origin: Scenario | None) -> Scenario | None:
        """The baseline of a load (None: not a load, or one its origin cannot make: the load
        itself was valid, so it is not refused for that; its origin stands in)."""
        if origin is None:
            return None
        try:
            return self._baseline(origin)
        except (ScenarioError, ValueError, TypeError, KeyError, IndexError) as exc:
            print(f"formation-playground: no baseline for {origin.name!r}: {exc}")
            return None

    @staticmethod
    def _report(callback: Callable, *values: object) -> None:
        try:
            callback(*values)
        except Exception as exc:  # a broken listener must not kill the worker
            print(f"formation-playground: listener failed: {exc!r}")
