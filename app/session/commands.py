"""What a session can be asked to do: one typed command per kind.

Any thread (a GUI callback, the validation worker) puts a command on the session's queue; the
session's turn applies them, in order, before it steps (``Session._apply`` holds the table of
which method applies which kind). ``fleet`` None means every fleet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_playground import Certificate, GainChange, Scenario, Simulation

from .validation import Accepted, Request


@dataclass(frozen=True)
class Run:
    """Run (True) or pause (False); running again after the end replays from the start."""

    running: bool


@dataclass(frozen=True)
class SetSpeed:
    speed: float  # sim seconds per wall second


@dataclass(frozen=True)
class StopAtEnd:
    """Pause when the run reaches the scenario's duration (Replay runs it again)."""

    stop: bool


@dataclass(frozen=True)
class StepOnce:
    """Pause and advance one step of dt."""


@dataclass(frozen=True)
class Reset:
    """Every fleet back to its initial state; after a divergence or the end it runs again."""


@dataclass(frozen=True)
class Kick:
    uav: int
    displacement: np.ndarray  # m, inertial
    fleet: int | None = None


@dataclass(frozen=True)
class Hold:
    """Hold a UAV at ``position`` (a drag of the gizmo) until :class:`Release`."""

    uav: int
    position: np.ndarray  # m, inertial
    fleet: int | None = None


@dataclass(frozen=True)
class Release:
    pass


@dataclass(frozen=True)
class SetGains:
    """Gains straight into the running simulations: no validation of the whole scenario, no
    new reference (none of them enters it)."""

    change: GainChange
    fleet: int | None = None


@dataclass(frozen=True)
class Apply:
    """The validation worker accepted a fleet's draft."""

    fleet: int
    accepted: Accepted


@dataclass(frozen=True)
class Refused:
    """The validation worker refused a fleet's draft: the simulation keeps its settings."""

    fleet: int
    request: Request
    message: str  # why, for the tab


@dataclass(frozen=True)
class Certified:
    """The certificate of a fleet's scenario after a gain change."""

    fleet: int
    scenario: Scenario
    certificate: Certificate


@dataclass(frozen=True)
class Call:
    """Run ``function(sim)`` on the session's thread (tests, exports of the live state)."""

    function: Callable[[Simulation], Any]
    fleet: int = 0


Command = (
    Run | SetSpeed | StopAtEnd | StepOnce | Reset | Kick | Hold | Release | SetGains | Apply
    | Refused | Certified | Call
)  # fmt: skip
