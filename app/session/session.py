"""One playground session: one or more fleets stepped on one clock, paced to wall time.

The session's turns (:meth:`Session.tick`) own the fleets (one Simulation each); they run on
a scheduler's thread (sim_scheduler.py), one the session has to itself or one that a
playground's sessions share. Everything else (GUI callbacks, the validation workers) talks to
the session through methods that only put commands on a queue, which makes its next turn due
at once; the turn applies them before it steps. It calls the render hooks at rates
independent of dt: ``on_frame`` (scene, 30 Hz wall), ``on_plot`` (10 Hz) and ``on_status``
(4 Hz); a playground's governor lowers them for every tab alike under load
(frame_governor.py). The simulation is stepped in chunks just before each of them. Compare
mode is the same loop with several fleets: every tick steps each fleet by the same dt, so they
share one clock and one Pause/Reset.
"""

from __future__ import annotations

import copy
import queue
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from formation_playground import (
    Certificate,
    DivergenceError,
    GainChange,
    Recording,
    Scenario,
    Simulation,
    simulate,
)
from formation_playground.scenario.expect import Expectations, from_metrics

from ..server.frame_governor import FixedPace, FrameGovernor
from . import snapshot as snapshots
from .edits import Draft
from .fleets import SINGLE_FLEET, Fleet, FleetSpec, uniform_gain, with_communication, with_gains
from .history import PlotHistory
from .provenance import mark_edited, mark_scenario_edited
from .recent_run import RecentRun
from .scheduler import SimScheduler
from .validation import Accepted, ScenarioWorker, validate

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
#: Sim time between plot/npz samples (s); also sets the plot window (capacity x this).
SAMPLE_INTERVAL = 0.05
#: The plot window covers the whole run up to this long (s), and at least MIN_WINDOW.
MAX_WINDOW, MIN_WINDOW = 120.0, 20.0
#: The real-time factor is measured over this much wall time (s).
RTF_WINDOW = 2.0
#: Backlog of sim time (in wall seconds of it) kept before the pacer gives up catching up.
MAX_BACKLOG = 0.25
#: UAV-steps per compiled call while catching up (about 12 ms at 2.5 us per UAV-step).
STEP_WORK = 5000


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
            return f"PAUSED: {self.diverged}. Press Reset."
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
class Hooks:
    """Listeners called from the sim thread (frame, plot, status) or a worker (scenario).

    ``on_frame`` and ``on_plot`` get one snapshot / history per fleet, in fleet order;
    ``on_scenario`` gets the index of the fleet whose settings were accepted."""

    on_frame: Callable[[tuple[snapshots.Snapshot, ...]], None] = lambda snaps: None
    on_plot: Callable[[tuple[PlotHistory, ...]], None] = lambda histories: None
    on_status: Callable[[Status], None] = lambda status: None
    on_scenario: Callable[[int, Scenario, Certificate, bool], None] = lambda k, s, c, r: None
    on_rejected: Callable[[str], None] = lambda message: None
    #: Asked before each periodic frame and plot: False skips it (the tab has not read the
    #: last one yet), so a tab that reads nothing costs nothing.
    frame_wanted: Callable[[], bool] = lambda: True
    #: The tab is in the background: no frames or plots, and none counted as skipped.
    tab_hidden: Callable[[], bool] = lambda: False


@dataclass
class _Pacing:
    speed: float = 1.0
    running: bool = True
    debt: float = 0.0  # sim time owed to wall time
    stop_at_end: bool = False  # pause at the scenario's duration (then Replay)
    finished: bool = False  # paused because the run reached its duration
    samples: deque = field(default_factory=lambda: deque(maxlen=512))  # (wall, sim t)
    step_costs: deque = field(default_factory=lambda: deque(maxlen=200))


class Session:
    def __init__(
        self,
        scenario: Scenario,
        *,
        fleets: Sequence[FleetSpec] | None = None,
        dt: float = 0.02,
        frame_hz: float = 30.0,
        plot_hz: float = 10.0,
        status_hz: float = 4.0,
        pacer: FixedPace | FrameGovernor | None = None,
        hooks: Hooks | None = None,
        running: bool = True,
        stop_at_end: bool = False,
        name: str = "session",
        scheduler: SimScheduler | None = None,
    ) -> None:
        """``scheduler``: the thread that runs this session's turns, shared with other sessions
        (None: a thread of its own, named ``<name>-sim``)."""
        self.hooks = hooks or Hooks()
        self.name = name
        self.dt = dt
        #: The frame, plot and status periods (a server's governor lowers them under load).
        self.pacer = pacer or FixedPace(frame_hz, plot_hz, status_hz)
        self._backlog_peak = 0.0  # largest sim-time backlog since the governor last looked
        self._frames_due = self._frames_skipped = 0  # since the governor last looked
        self.specs: tuple[FleetSpec, ...] = tuple(fleets) if fleets else (SINGLE_FLEET,)
        self._lock = threading.Lock()  # guards the drafts and the published read-outs
        window = window_samples(scenario.duration, dt)
        self._fleets = [
            Fleet.start(spec, _fleet_scenario(scenario, spec), dt, window) for spec in self.specs
        ]
        self._scheduler = scheduler if scheduler is not None else SimScheduler(name=f"{name}-sim")
        self._commands = _Commands(lambda: self._scheduler.wake(self))
        self._pacing = _Pacing(running=running, stop_at_end=stop_at_end)
        self._error: str | None = None
        self._stop = threading.Event()
        self._status = self._make_status()
        self.steps_taken = 0
        self.frames_published = 0
        self._workers = [
            ScenarioWorker(
                lambda accepted, k=k: self._accepted(k, accepted),
                lambda message, version, k=k: self._rejected(k, message, version),
                name=f"{name}-worker{k}",
                on_certified=lambda scenario, cert, k=k: self._commands.put(
                    ("certified", k, scenario, cert)
                ),
            )
            for k in range(len(self._fleets))
        ]
        self._own_scheduler = scheduler is None
        self._started = False  # the first turn shows the initial state
        self._last = self._next_frame = self._next_plot = self._next_status = 0.0

    # ---- lifecycle ---------------------------------------------------------------------------
    def start(self) -> Session:
        self._scheduler.add(self)
        return self

    def close(self) -> None:
        self._stop.set()
        self._scheduler.remove(self)  # waits for a turn in progress
        if self._own_scheduler:
            self._scheduler.close()
        for worker in self._workers:
            worker.close()

    @property
    def alive(self) -> bool:
        return not self._stop.is_set() and self._scheduler.has(self)

    # ---- reading (any thread) ------------------------------------------------------------------
    @property
    def clock(self) -> float:
        """The simulation time now (s; the status line's ``t`` lags it by up to its period)."""
        return self._fleets[0].sim.t

    @property
    def fleet_count(self) -> int:
        return len(self._fleets)

    @property
    def compare(self) -> bool:
        return len(self._fleets) > 1

    @property
    def scenario(self) -> Scenario:
        """The scenario fleet 0 runs (its last accepted draft)."""
        return self.fleet_scenario(0)

    def fleet_scenario(self, fleet: int) -> Scenario:
        with self._lock:
            return self._fleets[fleet].scenario

    @property
    def certificate(self) -> Certificate:
        return self.fleet_certificate(0)

    def fleet_certificate(self, fleet: int) -> Certificate:
        with self._lock:
            return self._fleets[fleet].certificate

    @property
    def status(self) -> Status:
        with self._lock:
            return self._status

    def draft(self, fleet: int = 0) -> Draft:
        with self._lock:
            return copy.deepcopy(self._fleets[fleet].draft)

    @property
    def _recent(self) -> RecentRun:  # fleet 0's ring (tests read its length)
        return self._fleets[0].recent

    def settled(self) -> bool:
        """No draft waiting for validation and no command waiting for the sim thread."""
        workers_idle = all(worker.idle() for worker in self._workers)
        return workers_idle and self._commands.unfinished_tasks == 0

    # ---- requests (any thread; they only queue work) -----------------------------------------
    def _targets(self, fleet: int | None) -> range:
        if fleet is None:
            return range(len(self._fleets))
        if not 0 <= fleet < len(self._fleets):
            raise ValueError(f"fleet must be in [0, {len(self._fleets) - 1}], not {fleet}")
        return range(fleet, fleet + 1)

    def edit(self, change: Callable[[Draft], Draft], fleet: int | None = None) -> None:
        """Apply a pure edit to the draft of ``fleet`` (None: every fleet); the worker
        validates it and the sim picks it up."""
        for k in self._targets(fleet):
            with self._lock:
                f = self._fleets[k]
                try:
                    f.draft = mark_edited(change(f.draft))
                except (ValueError, KeyError, IndexError, TypeError) as exc:
                    self._report_rejected(str(exc))
                    return
                draft, version = copy.deepcopy(f.draft), self._next_version(f)
            self._workers[k].submit(draft, version=version)

    def change_gains(self, change: GainChange, fleet: int | None = None) -> None:
        """Gains (α_i, β_i, K_ω, k, σ) straight into the running simulation of ``fleet``
        (None: every fleet). They play no part in the reference, so the sim thread applies
        them at once, without validating the scenario or re-sampling its reference; the
        guarantee is certified again in the background (issue 10, item 3)."""
        for k in self._targets(fleet):
            with self._lock:
                f = self._fleets[k]
                try:
                    f.draft = mark_edited(change.apply_to_data(f.draft))
                except ValueError as exc:
                    self._report_rejected(str(exc))
                    return
                f.version += 1
                version = f.version
            self._commands.put(("gains", k, change, version))

    @staticmethod
    def _next_version(f: Fleet) -> int:
        """Number a draft that goes to the worker (call under the lock)."""
        f.version += 1
        f.submitted = f.version
        return f.version

    def set_gains(self, fleet: int, alpha: float, beta: float) -> None:
        """α_i = alpha and β_i = beta on every UAV of one fleet."""
        self.change_gains(GainChange(alpha=alpha, beta=beta), fleet=fleet)

    def gains(self, fleet: int) -> tuple[float, float]:
        """The fleet's (α, β) as drafted: the common values, or the means."""
        draft = self.draft(fleet)
        return uniform_gain(draft, "alpha"), uniform_gain(draft, "beta")

    def load(self, scenario: Scenario, keep_gains: bool | None = None) -> None:
        """Replace every setting by ``scenario`` (a preset or file) and reset.

        In compare mode (``keep_gains`` None or True) each fleet keeps its α, β: the fleets
        stay a comparison of gains on the new scenario."""
        keep = self.compare if keep_gains is None else keep_gains
        base = scenario.model_dump(mode="json")
        for k in range(len(self._fleets)):
            draft = base
            if keep:
                alpha, beta = self.gains(k)
                draft = with_gains(base, alpha, beta)
                if draft["uavs"] != base["uavs"]:
                    draft = mark_edited(draft)
            with self._lock:
                self._fleets[k].draft = draft
                draft, version = copy.deepcopy(draft), self._next_version(self._fleets[k])
            self._workers[k].submit(draft, reset=True, version=version)

    def load_fleets(self, scenarios: Sequence[Scenario]) -> None:
        """Give each fleet its own scenario (a lesson step), reset, and run."""
        if len(scenarios) != len(self._fleets):
            raise ValueError(f"need {len(self._fleets)} scenarios, got {len(scenarios)}")
        for k, scenario in enumerate(scenarios):
            draft = scenario.model_dump(mode="json")
            with self._lock:
                self._fleets[k].draft = copy.deepcopy(draft)
                version = self._next_version(self._fleets[k])
            self._workers[k].submit(draft, reset=True, version=version)
        self._commands.put(("running", True))

    def pause(self) -> None:
        self._commands.put(("running", False))

    def resume(self) -> None:
        self._commands.put(("running", True))

    def step_once(self) -> None:
        self._commands.put(("step",))

    def reset(self) -> None:
        """Restart every fleet from the initial state (after a divergence or the end of the
        run it also runs again; a paused session stays paused)."""
        self._commands.put(("reset",))

    def replay(self) -> None:
        """Restart every fleet and run."""
        self._commands.put(("reset",))
        self._commands.put(("running", True))

    def set_speed(self, speed: float) -> None:
        self._commands.put(("speed", float(min(8.0, max(0.125, speed)))))

    def set_stop_at_end(self, stop: bool) -> None:
        """Pause when the run reaches the scenario's duration (Replay runs it again)."""
        self._commands.put(("stop_at_end", bool(stop)))

    def kick(self, uav: int, displacement: np.ndarray, fleet: int | None = None) -> None:
        """Displace one UAV of ``fleet`` (None: the same UAV of every fleet)."""
        self._commands.put(("kick", int(uav), np.asarray(displacement, dtype=float), fleet))

    def hold(self, uav: int, position: np.ndarray, fleet: int | None = None) -> None:
        """Hold a UAV at ``position`` (a mouse drag) until :meth:`release`."""
        self._commands.put(("hold", int(uav), np.asarray(position, dtype=float), fleet))

    def release(self) -> None:
        self._commands.put(("release",))

    def call(self, function: Callable[[Simulation], object], fleet: int = 0) -> None:
        """Run ``function(sim)`` on the sim thread (tests, exports that need the live state)."""
        self._commands.put(("call", function, fleet))

    def export_json(self, fleet: int = 0, with_expect: bool = False) -> str:
        """The fleet's scenario as JSON; ``with_expect``: with a starting ``expect`` section
        measured on a headless run of it, so that a setting found live becomes a check."""
        scenario = self.fleet_scenario(fleet)
        if with_expect:
            scenario = with_measured_expect(scenario)
        return scenario.to_json()

    def export_npz(self, fleet: int = 0) -> bytes:
        done: queue.Queue = queue.Queue()
        f = self._fleets[fleet]
        self.call(lambda sim: done.put((sim.scenario, f.recent.copy())), fleet)
        scenario, ring = done.get(timeout=10)
        return ring.npz_bytes(scenario)

    # ---- worker callbacks ----------------------------------------------------------------------
    def _accepted(self, fleet: int, accepted: Accepted) -> None:
        self._commands.put(("apply", accepted, fleet))

    def _rejected(self, fleet: int, message: str, version: int) -> None:
        self._commands.put(("rejected", fleet, version))
        self._report_rejected(message)

    def _report_rejected(self, message: str) -> None:
        try:
            self.hooks.on_rejected(message)
        except Exception as exc:
            print(f"formation-playground: on_rejected failed: {exc!r}")

    # ---- the turns (on the scheduler's thread) --------------------------------------------------
    def tick(self) -> float:
        """One turn: apply the commands, step up to now, publish what is due. Returns when
        (time.monotonic()) the next turn is due: the next frame, or at once for a command."""
        now = time.monotonic()
        if not self._started:  # the initial state, before the first (maybe slow) step
            self._started = True
            self._last = self._next_frame = self._next_plot = self._next_status = now
            try:
                self._publish_frame()
                self._publish_status()
            except Exception:
                traceback.print_exc()
        try:
            self._drain_commands()
            pace = self.pacer.pace
            now = time.monotonic()
            self._advance(now - self._last, frame=pace.frame)
            self._last = now
            now = time.monotonic()
            # The simulation is stepped in chunks just before each frame, plot or status
            # (sim time in between is never shown): one turn per frame, not per dt.
            frame_due, plot_due = now >= self._next_frame, now >= self._next_plot
            if frame_due:
                self._next_frame = max(self._next_frame + pace.frame, now)
            if plot_due:
                self._next_plot = max(self._next_plot + pace.plot, now)
            # Asked once for both: a frame queued now is unread an instant later.
            if (frame_due or plot_due) and self._wanted():
                if frame_due:
                    self._publish_frame()
                if plot_due:
                    self._call(self.hooks.on_plot, tuple(f.history for f in self._fleets))
            if now >= self._next_status:
                self._next_status = max(self._next_status + pace.status, now)
                self._publish_status()
            # Plots and the status line go out at the first frame turn after they are due:
            # one turn per frame, whatever their rates.
            return self._next_frame
        except Exception as exc:  # no input may stop the session: pause and show it
            traceback.print_exc()
            self._pacing.running = False
            self._error = f"{type(exc).__name__}: {exc}"
            self._publish_status()
            return time.monotonic() + 0.1

    def _wanted(self) -> bool:
        if self.hooks.tab_hidden():
            return False
        self._frames_due += 1
        try:
            wanted = bool(self.hooks.frame_wanted())
        except Exception:
            wanted = True
        self._frames_skipped += not wanted
        return wanted

    def take_frame_counts(self) -> tuple[int, int]:
        """(frames and plots due, of them skipped as unread or hidden) since the last call."""
        counts = (self._frames_due, self._frames_skipped)
        self._frames_due = self._frames_skipped = 0
        return counts

    def take_backlog_peak(self) -> float:
        """How far (s of wall time) the simulation fell behind real time since the last call:
        time it lost to the backlog cap, or sim time it could not step before a frame."""
        peak, self._backlog_peak = self._backlog_peak, 0.0
        return peak

    def _halted(self) -> bool:
        """A fleet diverged or the run reached its end: the clock stands still."""
        return self._pacing.finished or any(f.diverged for f in self._fleets)

    def _drain_commands(self) -> None:
        while True:
            try:
                item = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                self._apply(item)
            finally:
                self._commands.task_done()

    def _apply(self, item: tuple) -> None:
        kind = item[0]
        pacing = self._pacing
        if kind == "running":
            pacing.running = bool(item[1])
            pacing.debt = 0.0
            pacing.samples.clear()
            if pacing.running:
                self._error = None
                if pacing.finished:  # Resume after the end replays from the start
                    self._reset_all()
        elif kind == "speed":
            pacing.speed = item[1]
            pacing.samples.clear()
        elif kind == "stop_at_end":
            pacing.stop_at_end = item[1]
            if not item[1] and pacing.finished:
                pacing.finished = False
                pacing.running = True
        elif kind == "step":
            pacing.running = False
            if not self._halted():
                self._step(1)
        elif kind == "reset":
            halted = self._halted()
            self._reset_all()
            if halted:  # a divergence or the end stopped the clock, not the user: run again
                pacing.running = True
        elif kind == "kick":
            for k in self._targets(item[3]):
                self._fleets[k].sim.kick(item[1], item[2])
        elif kind == "hold":
            for k in self._targets(item[3]):
                f = self._fleets[k]
                if 0 <= item[1] < f.sim.model.n:
                    f.held = (item[1], item[2])
                    self._hold_now(f)
        elif kind == "release":
            for f in self._fleets:
                f.held = None
        elif kind == "apply":
            self._apply_scenario(item[2], item[1])
        elif kind == "gains":
            self._apply_gains(*item[1:])
        elif kind == "certified":
            self._certified(*item[1:])
        elif kind == "rejected":  # the sim keeps its settings; that draft is done with
            f = self._fleets[item[1]]
            f.applied = max(f.applied, item[2])
            f.gain_log = [(v, c) for v, c in f.gain_log if v > f.applied]
        elif kind == "call":
            item[1](self._fleets[item[2]].sim)
        self._publish_status()

    def _reset_all(self) -> None:
        for f in self._fleets:
            f.sim.reset()
        self._after_reset()

    def _apply_gains(self, k: int, change: GainChange, version: int) -> None:
        f = self._fleets[k]
        with self._lock:
            drafts_pending = f.submitted > f.applied
        if not drafts_pending:  # no draft in the worker that they would have to go on top of
            f.gain_log.clear()
        f.gain_log.append((version, change))
        if change.uav is None or change.uav < f.sim.model.n:  # else a resize is on its way
            f.sim.set_gains(change)
        with self._lock:
            f.scenario = mark_scenario_edited(f.sim.scenario)
        f.recent.clear()  # a Result pairs its arrays with one scenario
        self._workers[k].certify(f.scenario)  # the panel follows when it is certified

    def _certified(self, k: int, scenario: Scenario, certificate: Certificate) -> None:
        f = self._fleets[k]
        if scenario is not f.scenario:
            return  # a later change is being certified
        with self._lock:
            f.certificate = certificate
        self._call(self.hooks.on_scenario, k, scenario, certificate, False)

    def _apply_scenario(self, k: int, accepted: Accepted) -> None:
        f = self._fleets[k]
        old_n = f.sim.model.n
        if accepted.reset:
            f.sim.reset(accepted.scenario)
        else:
            f.sim.update(accepted.scenario)
        # Gain changes made after that draft went to the worker go on top of it again.
        f.applied = accepted.version
        f.gain_log = [(v, c) for v, c in f.gain_log if v > accepted.version]
        for _, change in f.gain_log:
            if change.uav is None or change.uav < f.sim.model.n:
                f.sim.set_gains(change)
        scenario, certificate = accepted.scenario, accepted.certificate
        if f.gain_log:
            scenario = mark_scenario_edited(f.sim.scenario)
            self._workers[k].certify(scenario)
        with self._lock:
            f.scenario, f.certificate = scenario, certificate
        if accepted.reset or accepted.scenario.n != old_n:
            f.held = None
            # One clock: a fleet that restarts restarts them all, so they stay comparable.
            for other in self._fleets:
                if other is not f:
                    other.sim.reset()
            self._after_reset()
        else:
            f.recent.clear()  # a Result pairs its arrays with one scenario
        self._call(
            self.hooks.on_scenario, k, accepted.scenario, accepted.certificate, accepted.reset
        )
        self._publish_frame()

    def _after_reset(self) -> None:
        self._error = None
        self._pacing.debt = 0.0
        self._pacing.finished = False
        self._pacing.samples.clear()
        for f in self._fleets:
            f.diverged = None
            f.history = PlotHistory(f.sim.model.n, window_samples(f.scenario.duration, self.dt))
            f.recent.clear(f.sim.model.n)
        self._publish_frame()
        self._call(self.hooks.on_plot, tuple(f.history for f in self._fleets))

    def _advance(self, wall_elapsed: float, frame: float) -> None:
        """Step what ``wall_elapsed`` s of wall time owe, for at most one ``frame`` period."""
        deadline = time.monotonic() + frame
        pacing = self._pacing
        if not pacing.running or self._halted():
            return
        pacing.debt += wall_elapsed * pacing.speed
        # Never build an unbounded backlog: beyond MAX_BACKLOG past what a turn owes at this
        # frame period the sim simply runs slower than asked, and the measured real-time
        # factor (and the warning) says so. The governor hears of any time lost here, and of a
        # backlog left after stepping (below). (A cap of MAX_BACKLOG alone was less than a turn
        # owes below 4 frames/s: at the governor's 3 the sim ran at 0.78x real time, and the
        # governor, told it was behind, kept the rate there.)
        cap = (MAX_BACKLOG + frame) * pacing.speed + self.dt
        if pacing.debt > cap:
            self._backlog_peak = max(self._backlog_peak, (pacing.debt - cap) / pacing.speed)
        pacing.debt = min(pacing.debt, cap)
        # Steps per call: all that is owed for a small fleet, about STEP_WORK UAV-steps for a
        # large one, so that the deadline is checked between calls.
        most = max(1, STEP_WORK // max(1, self._fleets[0].sim.model.n))
        while pacing.debt >= self.dt and time.monotonic() < deadline:
            owed = min(most, int(pacing.debt / self.dt + 1e-9))
            if not self._step(owed):
                return
            pacing.debt -= owed * self.dt
        self._backlog_peak = max(self._backlog_peak, pacing.debt / pacing.speed)
        pacing.samples.append((time.monotonic(), self._fleets[0].sim.t))

    def _step(self, count: int) -> bool:
        """``count`` clock ticks: every fleet steps dt each. False when the clock stopped.

        Each fleet's ticks are one compiled call that also takes the plot samples on the way
        (Simulation.step_sampled); they go one at a time while a UAV is held (it is put back
        after each), and stop at the end of the run."""
        per_sample = steps_per_sample(self.dt)
        left = count
        while left > 0:
            chunk = 1 if any(f.held is not None for f in self._fleets) else left
            if self._pacing.stop_at_end:
                to_end = int(np.ceil((self._end_time() - self._fleets[0].sim.t) / self.dt - 1e-9))
                chunk = max(1, min(chunk, to_end))
            left -= chunk
            start = time.perf_counter()
            for f in self._fleets:
                try:
                    samples = f.sim.step_sampled(chunk, per_sample, self.steps_taken)
                except DivergenceError as exc:
                    self._keep(f, exc.samples)  # type: ignore[attr-defined]
                    prefix = f"{f.spec.title}: " if f.spec.title else ""
                    f.diverged = (
                        f"{prefix}{_who(exc.uav)}diverged at t = {exc.t:.3f} s: {exc.reason}"
                    )
                    self._publish_status()
                    self._publish_frame()
                    return False
                self._keep(f, samples)
                if f.held is not None:
                    self._hold_now(f)
            self._pacing.step_costs.append((time.perf_counter() - start) / chunk)
            self.steps_taken += chunk
            if self._pacing.stop_at_end and self._fleets[0].sim.t >= self._end_time() - 1e-9:
                self._pacing.finished = True
                self._publish_status()
                return False
        return True

    @staticmethod
    def _keep(f: Fleet, samples: Recording) -> None:
        """A fleet's plot and export samples."""
        f.history.add(samples)
        f.recent.add(samples)

    def _end_time(self) -> float:
        return self._fleets[0].scenario.duration

    @staticmethod
    def _hold_now(f: Fleet) -> None:
        assert f.held is not None
        uav, position = f.held
        state = f.sim.state
        pos, vel = state.position.copy(), state.velocity.copy()
        pos[uav], vel[uav] = position, 0.0
        f.sim.set_state(replace(state, position=pos, velocity=vel))

    def _publish_frame(self) -> None:
        snaps = tuple(
            snapshots.build(
                f.sim.scenario, f.sim.state, f.sim.evaluation, snapshots.links_of(f.sim)
            )
            for f in self._fleets
        )
        self._call(self.hooks.on_frame, snaps)
        self.frames_published += 1

    def _make_status(self) -> Status:
        p = self._pacing
        rtf = None
        if len(p.samples) >= 2:
            while len(p.samples) > 2 and p.samples[-1][0] - p.samples[0][0] > RTF_WINDOW:
                p.samples.popleft()
            (w0, t0), (w1, t1) = p.samples[0], p.samples[-1]
            if w1 - w0 > 0.5:
                rtf = (t1 - t0) / (w1 - w0)
        diverged = "; ".join(f.diverged for f in self._fleets if f.diverged) or None
        running = p.running and not self._halted()
        lagging = bool(running and rtf is not None and rtf < 0.9 * p.speed)
        cost = float(np.mean(p.step_costs)) if p.step_costs else 0.0
        return Status(
            t=self._fleets[0].sim.t,
            running=running,
            speed=p.speed,
            real_time_factor=rtf if running else None,
            lagging=lagging,
            dt=self.dt,
            step_cost=cost,
            diverged=diverged,
            error=self._error,
            finished=self._end_time() if p.finished else None,
            fleets=len(self._fleets),
        )

    def _publish_status(self) -> None:
        status = self._make_status()
        with self._lock:
            self._status = status
        self._call(self.hooks.on_status, status)

    def _call(self, hook: Callable, *args: object) -> None:
        try:
            hook(*args)
        except Exception as exc:  # rendering problems must not stop the simulation
            self._error = f"display: {type(exc).__name__}: {exc}"


def with_measured_expect(scenario: Scenario) -> Scenario:
    """``scenario`` with the expectations its own headless run meets (expect.from_metrics), or
    ``diverges: true`` when that run diverges."""
    try:
        expect = from_metrics(simulate(scenario).metrics)
    except DivergenceError:
        expect = Expectations(diverges=True)
    return scenario.model_copy(update={"expect": expect})


def _who(uav: int) -> str:
    """ "UAV k " (1-based) for a divergence of one UAV, "" when no single UAV is at fault."""
    return f"UAV {uav + 1} " if uav >= 0 else ""


def _fleet_scenario(scenario: Scenario, spec: FleetSpec) -> Scenario:
    """The scenario of one fleet: ``scenario`` with the spec's gains and links (validated
    again)."""
    if spec.alpha is None and spec.beta is None and spec.communication is None:
        return scenario
    base = scenario.model_dump(mode="json")
    draft = with_gains(base, spec.alpha, spec.beta)
    if spec.communication is not None:
        draft = with_communication(draft, spec.communication)
    if draft == base:
        return scenario
    return validate(mark_edited(draft))


class _Commands(queue.Queue):
    """A session's command queue: putting a command makes the session's next turn due now."""

    def __init__(self, wake: Callable[[], None]) -> None:
        super().__init__()
        self._wake = wake

    def put(self, item: tuple, block: bool = True, timeout: float | None = None) -> None:
        super().put(item, block, timeout)
        self._wake()
