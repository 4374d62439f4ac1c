"""A session's clock: how much simulation time its turns owe to wall time, and its status line.

The fleets of a session share one clock. Each turn owes the wall time since the last one, times
the speed asked for (:meth:`Clock.owe`); the session then steps while it owes a whole dt and a
frame period has not passed. The debt is capped a little above what one turn owes, so a slow
machine runs the simulation slower than asked (the measured real-time factor says so) instead
of building a backlog it can never step; the governor hears of the time lost
(:meth:`Clock.take_backlog_peak`).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: The playback speeds offered (sim seconds per wall second).
SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
#: Sim time between plot/npz samples (s); also sets the plot window (capacity x this).
SAMPLE_INTERVAL = 0.05
#: The plot window covers the whole run up to this long (s), and at least MIN_WINDOW.
MAX_WINDOW, MIN_WINDOW = 120.0, 20.0
#: The real-time factor is measured over this much wall time (s).
RTF_WINDOW = 2.0
#: Backlog of sim time (in wall seconds of it) kept past what one turn owes.
MAX_BACKLOG = 0.25


def steps_per_sample(dt: float) -> int:
    """Steps of ``dt`` between two plot samples: SAMPLE_INTERVAL rounded to whole steps."""
    return max(1, round(SAMPLE_INTERVAL / dt))


def window_samples(duration: float, dt: float) -> int:
    """Plot samples that hold a whole run of ``duration`` s (clipped to the window bounds),
    sampled every :func:`steps_per_sample` steps of ``dt`` (at dt = 0.02 s that is 0.04 s, not
    SAMPLE_INTERVAL: a window counted in 0.05 s showed only 24 s of a 30 s run)."""
    seconds = min(MAX_WINDOW, max(MIN_WINDOW, duration))
    return int(np.ceil(seconds / (steps_per_sample(dt) * dt) - 1e-9)) + 2


@dataclass(frozen=True)
class Pace:
    """Periods (s) of a session's frames, plots and status line."""

    frame: float
    plot: float
    status: float


class FixedPace:
    """A constant pace (a session on its own, tests); a server's governor varies it."""

    def __init__(self, frame_hz: float = 30.0, plot_hz: float = 10.0, status_hz: float = 4.0):
        self.pace = Pace(1.0 / frame_hz, 1.0 / plot_hz, 1.0 / status_hz)


def reset_label(fleets: int) -> str:
    """The Run folder's restart button, as it reads (and as messages name it)."""
    return "Restart all" if fleets > 1 else "Reset"


@dataclass(frozen=True)
class Status:
    t: float
    running: bool
    speed: float
    real_time_factor: float | None  # measured sim s per wall s (None: not measured yet)
    lagging: bool  # the machine cannot keep up with the requested speed
    dt: float
    step_cost: float  # mean wall seconds per clock tick (every fleet stepped once), recent
    diverged: str | None = None  # what happened, when; None while healthy
    error: str | None = None  # an unexpected failure the loop survived
    finished: float | None = None  # the run stopped at this duration (s); None otherwise
    fleets: int = 1

    def text(self) -> str:
        if self.diverged:
            return f"PAUSED: {self.diverged}. Press **{reset_label(self.fleets)}**."
        if self.finished is not None:
            return (
                f"t = {self.t:.2f} s · **finished**: the run ends at the scenario's "
                f"{self.finished:g} s. Press **Replay** to watch it again."
            )
        state = "running" if self.running else "paused"
        rtf = "–" if self.real_time_factor is None else f"{self.real_time_factor:.2f}×"
        line = f"t = {self.t:.2f} s · {state} · asked {self.speed:g}× · real-time factor {rtf}"
        if self.fleets > 1:
            line += f" ({self.fleets} fleets)"
        if self.lagging:
            line += " ⚠ this machine cannot keep up: sim runs slower than asked"
        if self.error:
            line += f" · error: {self.error}"
        return line


@dataclass
class Clock:
    """The pacing state of one session; used by its turns only (one thread)."""

    dt: float
    speed: float = 1.0
    running: bool = True
    stop_at_end: bool = False  # pause at the scenario's duration (then Replay)
    finished: bool = False  # paused because the run reached its duration
    debt: float = 0.0  # sim time owed to wall time, s
    backlog_peak: float = 0.0  # the largest backlog (s of wall time) since the governor looked
    samples: deque = field(default_factory=lambda: deque(maxlen=512))  # (wall, sim t)
    step_costs: deque = field(default_factory=lambda: deque(maxlen=200))

    def restart(self) -> None:
        """Forget what was owed and measured (a reset, a pause, a new speed)."""
        self.debt = 0.0
        self.samples.clear()

    def owe(self, wall_elapsed: float, frame: float) -> None:
        """Add what ``wall_elapsed`` s of wall time owe, capped at MAX_BACKLOG past what a turn
        of one ``frame`` period owes (a cap of MAX_BACKLOG alone is less than a turn owes below
        4 frames/s: the simulation would then run slower than real time at a low frame rate)."""
        self.debt += wall_elapsed * self.speed
        cap = (MAX_BACKLOG + frame) * self.speed + self.dt
        if self.debt > cap:
            self.backlog_peak = max(self.backlog_peak, (self.debt - cap) / self.speed)
        self.debt = min(self.debt, cap)

    def steps_owed(self, most: int) -> int:
        """Whole steps of dt owed now, at most ``most``."""
        return min(most, int(self.debt / self.dt + 1e-9))

    def stepped(self, steps: int) -> None:
        self.debt -= steps * self.dt

    def caught_up(self, sim_t: float) -> None:
        """After a turn's steps: what is still owed counts as backlog; a rate sample."""
        self.backlog_peak = max(self.backlog_peak, self.debt / self.speed)
        self.samples.append((time.monotonic(), sim_t))

    def take_backlog_peak(self) -> float:
        peak, self.backlog_peak = self.backlog_peak, 0.0
        return peak

    def real_time_factor(self) -> float | None:
        """Sim seconds per wall second over the last RTF_WINDOW s (None: too few samples)."""
        p = self.samples
        if len(p) < 2:
            return None
        while len(p) > 2 and p[-1][0] - p[0][0] > RTF_WINDOW:
            p.popleft()
        (w0, t0), (w1, t1) = p[0], p[-1]
        return (t1 - t0) / (w1 - w0) if w1 - w0 > 0.5 else None

    def mean_step_cost(self) -> float:
        return float(np.mean(self.step_costs)) if self.step_costs else 0.0
