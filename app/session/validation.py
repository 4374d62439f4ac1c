"""Turning scenario drafts into validated Scenarios and certificates, off the GUI hot path.

Validating a Scenario samples its reference (~0.3 s) and so does ``certify``; a worker thread
does both, coalescing bursts of slider moves into one validation of the latest draft.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import ValidationError

from formation_playground import Certificate, Scenario, ScenarioError, certify
from formation_playground.errors import format_errors
from formation_playground.scenario.scenario import reference_thrust_per_mass

from .edits import Draft


def validate(draft: Draft) -> Scenario:
    """The draft as a Scenario through the core's models; ScenarioError names bad fields."""
    try:
        return Scenario.model_validate(draft)
    except ValidationError as exc:
        raise ScenarioError(format_errors(exc, "settings")) from exc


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


@dataclass(frozen=True)
class Accepted:
    scenario: Scenario
    certificate: Certificate
    reset: bool
    version: int = 0  # the draft's number (Fleet.version) when it was submitted


class ScenarioWorker:
    """Validates the latest draft in a thread; reports Accepted or a rejection message (with
    the draft's version).

    ``submit`` only stores the draft and wakes the thread: it is safe to call from any GUI
    callback. Drafts submitted while one is being validated are coalesced (latest wins; a
    pending reset request is kept). ``certify`` asks for the certificate of a scenario that is
    already valid (after a gain change), reported to ``on_certified``; drafts go first.
    """

    def __init__(
        self,
        on_accepted: Callable[[Accepted], None],
        on_rejected: Callable[[str, int], None],
        name: str = "scenario-worker",
        on_certified: Callable[[Scenario, Certificate], None] | None = None,
    ) -> None:
        self._on_accepted, self._on_rejected = on_accepted, on_rejected
        self._on_certified = on_certified
        self._cond = threading.Condition()
        self._draft: Draft | None = None
        self._version = 0
        self._to_certify: Scenario | None = None
        self._reset = False
        self._busy = False
        self._stop = False
        self._cache = CertificateCache()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, draft: Draft, reset: bool = False, version: int = 0) -> None:
        with self._cond:
            self._draft, self._version = draft, version
            self._reset = self._reset or reset
            self._cond.notify()

    def certify(self, scenario: Scenario) -> None:
        with self._cond:
            self._to_certify = scenario
            self._cond.notify()

    def idle(self) -> bool:
        with self._cond:
            return self._draft is None and self._to_certify is None and not self._busy

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._draft is None and self._to_certify is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                draft, reset, version = self._draft, self._reset, self._version
                to_certify = self._to_certify if draft is None else None
                if draft is None:
                    self._to_certify = None
                self._draft, self._reset, self._busy = None, False, True
            try:
                if to_certify is not None:
                    cert = self._cache.certify(to_certify)
                    if self._on_certified is not None:
                        self._report(self._on_certified, to_certify, cert)
                    continue
                scenario = validate(draft)  # type: ignore[arg-type]
                cert = self._cache.certify(scenario)
            except (ScenarioError, ValueError, TypeError, KeyError, IndexError) as exc:
                self._report(self._on_rejected, str(exc), version)
            else:
                self._report(self._on_accepted, Accepted(scenario, cert, reset, version))
            finally:
                with self._cond:
                    self._busy = False

    @staticmethod
    def _report(callback: Callable, *values: object) -> None:
        try:
            callback(*values)
        except Exception as exc:  # a broken listener must not kill the worker
            print(f"formation-playground: listener failed: {exc!r}")
