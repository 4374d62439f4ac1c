"""One playground session: one or more fleets stepped on one clock, paced to wall time.

The session's turns (:meth:`Session.tick`) own the fleets (one Simulation each, fleets.py);
they run on a scheduler's thread (scheduler.py), one the session has to itself or one that a
playground's sessions share. Every other thread (GUI callbacks, the validation worker) talks to
the session through methods that put a typed command on its queue (commands.py), which makes
its next turn due at once; the turn applies the commands before it steps. A gain slider is one
such command: the turn hands it to the simulation, whose Model is the only record of the gains.
Edits of anything else (masses, the graph, the route) are validated off the turns by a worker
(validation.py), which samples the reference; the gain changes made meanwhile are applied again
on top of the accepted scenario.

A turn calls the render hooks at rates independent of dt: ``on_frame`` (the scene), ``on_plot``
and ``on_status``, at the periods of the session's pacer (a playground's governor lowers them
for every tab alike under load). The simulation is stepped just before each of them. Compare
mode is the same loop with several fleets: every tick steps each fleet by the same dt, so they
share one clock and one Pause/Reset.
"""

from __future__ import annotations

import queue
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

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

from . import commands as c
from . import snapshot as snapshots
from .clock import Clock, FixedPace, Pace, Status, steps_per_sample, window_samples
from .edits import Draft
from .fleets import (
    SINGLE_FLEET,
    Fleet,
    Fleets,
    FleetSpec,
    fleet_title,
    mean_gains,
    with_communication,
)
from .history import PlotHistory
from .provenance import exported
from .scheduler import SimScheduler
from .validation import Edit, Request, ScenarioWorker, validate

#: UAV-steps per compiled call while catching up (about 12 ms at 2.5 us per UAV-step): the
#: frame's deadline is checked between calls.
STEP_WORK = 5000


class Pacer(Protocol):
    """Where a session reads the periods of its frames, plots and status line."""

    @property
    def pace(self) -> Pace: ...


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
        pacer: Pacer | None = None,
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
        self._frames_due = self._frames_skipped = 0  # since the governor last looked
        self.specs: tuple[FleetSpec, ...] = tuple(fleets) if fleets else (SINGLE_FLEET,)
        window = window_samples(scenario.duration, dt)
        self.fleets = Fleets(
            [
                Fleet.start(spec, _fleet_scenario(scenario, spec), scenario, dt, window)
                for spec in self.specs
            ]
        )
        self._scheduler = scheduler if scheduler is not None else SimScheduler(name=f"{name}-sim")
        self._own_scheduler = scheduler is None
        self._commands: queue.Queue[c.Command] = queue.Queue()
        self._clock = Clock(dt, running=running, stop_at_end=stop_at_end)
        self._error: str | None = None
        self._stop = threading.Event()
        self._status = self._make_status()
        self.steps_taken = 0
        self.frames_published = 0
        self._workers = [
            ScenarioWorker(
                lambda accepted, k=k: self._put(c.Apply(k, accepted)),
                lambda message, request, k=k: self._refused(k, message, request),
                name=f"{name}-worker{k}",
                on_certified=lambda scenario, cert, k=k: self._put(c.Certified(k, scenario, cert)),
                baseline=lambda origin, spec=spec: _fleet_scenario(origin, spec),
            )
            for k, spec in enumerate(self.specs)
        ]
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
    def sim_time(self) -> float:
        """The simulation time now (s; the status line's ``t`` lags it by up to its period)."""
        return self.fleets[0].sim.t

    @property
    def fleet_count(self) -> int:
        return len(self.fleets)

    @property
    def compare(self) -> bool:
        return len(self.fleets) > 1

    @property
    def scenario(self) -> Scenario:
        """The scenario fleet 0 runs."""
        return self.fleets.scenario(0)

    def fleet_scenario(self, fleet: int) -> Scenario:
        return self.fleets.scenario(fleet)

    def fleet_origin(self, fleet: int) -> Scenario:
        """The scenario fleet ``fleet`` was loaded as (a preset, a file), before any edit."""
        return self.fleets[fleet].origin

    @property
    def certificate(self) -> Certificate:
        return self.fleets.certificate(0)

    def fleet_certificate(self, fleet: int) -> Certificate:
        return self.fleets.certificate(fleet)

    def fleet_title(self, fleet: int) -> str:
        """The fleet's name as the page shows it, from its current gains (fleets.fleet_title)."""
        return fleet_title(self.specs[fleet], self.fleet_scenario(fleet))

    def preset_name(self) -> str:
        """What the Preset dropdown says: the preset's name, marked edited while the settings
        differ from it (Fleets.preset_name)."""
        return self.fleets.preset_name()

    def gains(self, fleet: int) -> tuple[float, float]:
        """The fleet's (α, β): the common values, or the means."""
        return mean_gains(self.fleet_scenario(fleet))

    @property
    def status(self) -> Status:
        with self.fleets.lock:
            return self._status

    def draft(self, fleet: int = 0) -> Draft:
        """The fleet's settings as plain data, with the edits still being validated."""
        return self.fleets.draft(fleet)

    def settled(self) -> bool:
        """No edit waiting for validation and no command waiting for the sim thread."""
        workers_idle = all(worker.idle() for worker in self._workers)
        return workers_idle and self._commands.unfinished_tasks == 0

    # ---- requests (any thread; they only queue work) -----------------------------------------
    def _put(self, command: c.Command) -> None:
        self._commands.put(command)
        self._scheduler.wake(self)

    def set_gains(self, change: GainChange, fleet: int | None = None) -> None:
        """Gains (α_i, β_i, K_ω, k, σ) into the running simulation of ``fleet`` (None: every
        fleet), at the sim thread's next turn; the guarantee is certified again in the
        background."""
        self.fleets.targets(fleet)  # a bad fleet index fails here, in the caller
        self._put(c.SetGains(change, fleet))

    def edit(self, change: Edit, fleet: int | None = None) -> None:
        """A pure edit of the settings of ``fleet`` (None: every fleet); the worker validates
        it and the sim picks it up."""
        for k in self.fleets.targets(fleet):
            self._workers[k].submit(self.fleets.request(k, edit=change))

    def load(self, scenario: Scenario, keep_gains: bool | None = None) -> None:
        """Replace every setting by ``scenario`` (a preset or file) and reset.

        In compare mode (``keep_gains`` None or True) each fleet keeps its α, β: the fleets
        stay a comparison of gains on the new scenario."""
        keep = self.compare if keep_gains is None else keep_gains
        base = scenario.model_dump(mode="json")
        for k in range(len(self.fleets)):
            draft = base
            if keep:
                alpha, beta = self.gains(k)
                draft = GainChange(alpha=alpha, beta=beta).apply_to_data(base)
            self._workers[k].submit(self.fleets.request(k, load=draft, origin=scenario))

    def load_fleets(self, scenarios: Sequence[Scenario], origin: Scenario | None = None) -> None:
        """Give each fleet its own scenario (a lesson step, made from ``origin``), reset, and
        run."""
        if len(scenarios) != len(self.fleets):
            raise ValueError(f"need {len(self.fleets)} scenarios, got {len(scenarios)}")
        for k, scenario in enumerate(scenarios):
            load = scenario.model_dump(mode="json")
            request = self.fleets.request(k, load=load, origin=origin or scenario)
            self._workers[k].submit(request)
        self._put(c.Run(True))

    def pause(self) -> None:
        self._put(c.Run(False))

    def resume(self) -> None:
        self._put(c.Run(True))

    def step_once(self) -> None:
        self._put(c.StepOnce())

    def reset(self) -> None:
        """Restart every fleet from the initial state (after a divergence or the end of the
        run it also runs again; a paused session stays paused)."""
        self._put(c.Reset())

    def replay(self) -> None:
        """Restart every fleet and run."""
        self._put(c.Reset())
        self._put(c.Run(True))

    def set_speed(self, speed: float) -> None:
        self._put(c.SetSpeed(float(min(8.0, max(0.125, speed)))))

    def set_stop_at_end(self, stop: bool) -> None:
        """Pause when the run reaches the scenario's duration (Replay runs it again)."""
        self._put(c.StopAtEnd(bool(stop)))

    def kick(self, uav: int, displacement: np.ndarray, fleet: int | None = None) -> None:
        """Displace one UAV of ``fleet`` (None: the same UAV of every fleet)."""
        self._put(c.Kick(int(uav), np.asarray(displacement, dtype=float), fleet))

    def hold(self, uav: int, position: np.ndarray, fleet: int | None = None) -> None:
        """Hold a UAV at ``position`` (a mouse drag) until :meth:`release`."""
        self._put(c.Hold(int(uav), np.asarray(position, dtype=float), fleet))

    def release(self) -> None:
        self._put(c.Release())

    def call(self, function: Callable[[Simulation], object], fleet: int = 0) -> None:
        """Run ``function(sim)`` on the sim thread (tests, exports that need the live state)."""
        self._put(c.Call(function, fleet))

    def export_json(self, fleet: int = 0, with_expect: bool = False) -> str:
        """The fleet's scenario as JSON; ``with_expect``: with a starting ``expect`` section
        measured on a headless run of it, so that a setting found live becomes a check."""
        scenario = self.exported_scenario(fleet)
        if with_expect:
            scenario = with_measured_expect(scenario)
        return scenario.to_json()

    def exported_scenario(self, fleet: int = 0) -> Scenario:
        """The fleet's scenario as an export names it: ``<name>-edited`` once it is no longer
        the scenario it was loaded as."""
        return exported(self.fleet_scenario(fleet), self.fleet_origin(fleet))

    def export_npz(self, fleet: int = 0) -> bytes:
        done: queue.Queue = queue.Queue()
        f = self.fleets[fleet]
        self.call(lambda sim: done.put(f.recent.copy()), fleet)
        ring = done.get(timeout=10)
        return ring.npz_bytes(self.exported_scenario(fleet))

    # ---- worker callbacks ----------------------------------------------------------------------
    def _refused(self, fleet: int, message: str, request: Request) -> None:
        # reported once the refusal is applied: the draft the tab then shows is without it
        self._put(c.Refused(fleet, request, message))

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
            # Asked once for both: a frame queued now is unread an instant later. A frame
            # that is not wanted is skipped (the next one shows newer state), but a plot
            # stays due until it goes out: a slow tab, caught up only now and then, would
            # otherwise get the frames and almost never the plots, which froze.
            if (frame_due or plot_due) and self._wanted():
                if frame_due:
                    self._publish_frame()
                if plot_due:
                    self._next_plot = max(self._next_plot + pace.plot, now)
                    self._call(self.hooks.on_plot, tuple(f.history for f in self.fleets))
            if now >= self._next_status:
                self._next_status = max(self._next_status + pace.status, now)
                self._publish_status()
            # Plots and the status line go out at the first frame turn after they are due:
            # one turn per frame, whatever their rates.
            return self._next_frame
        except Exception as exc:  # no input may stop the session: pause and show it
            traceback.print_exc()
            self._clock.running = False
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
        return self._clock.take_backlog_peak()

    def _halted(self) -> bool:
        """A fleet diverged or the run reached its end: the clock stands still."""
        return self._clock.finished or any(f.diverged for f in self.fleets)

    def _drain_commands(self) -> None:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                _APPLY[type(command)](self, command)
                self._publish_status()
            finally:
                self._commands.task_done()

    # ---- the commands ---------------------------------------------------------------------
    def _run(self, command: c.Run) -> None:
        clock = self._clock
        clock.running = command.running
        clock.restart()
        if clock.running:
            self._error = None
            if clock.finished:  # Resume after the end replays from the start
                self._reset_all()

    def _set_speed(self, command: c.SetSpeed) -> None:
        self._clock.speed = command.speed
        self._clock.samples.clear()

    def _stop_at_end(self, command: c.StopAtEnd) -> None:
        clock = self._clock
        clock.stop_at_end = command.stop
        if not command.stop and clock.finished:
            clock.finished = False
            clock.running = True

    def _step_once(self, command: c.StepOnce) -> None:
        self._clock.running = False
        if not self._halted():
            self._step(1)

    def _reset(self, command: c.Reset) -> None:
        if self._halted():  # a divergence or the end stopped the clock, not the user
            self._start_again()
        else:
            self._reset_all()

    def _start_again(self) -> None:
        """Restart every fleet and run (after the end of the run or a divergence)."""
        self._reset_all()
        self._clock.running = True

    def _kick(self, command: c.Kick) -> None:
        for k in self.fleets.targets(command.fleet):
            self.fleets[k].sim.kick(command.uav, command.displacement)

    def _hold(self, command: c.Hold) -> None:
        for k in self.fleets.targets(command.fleet):
            f = self.fleets[k]
            if 0 <= command.uav < f.sim.model.n:
                f.held = (command.uav, command.position)
                self._hold_now(f)

    def _release(self, command: c.Release) -> None:
        for f in self.fleets:
            f.held = None

    def _set_gains(self, command: c.SetGains) -> None:
        for k in self.fleets.targets(command.fleet):
            f = self.fleets[k]
            if command.change.uav is None or command.change.uav < f.sim.model.n:
                f.sim.set_gains(command.change)  # else a resize is on its way
            self.fleets.gains_applied(f, command.change)
            self._workers[k].certify(f.sim.scenario)  # the panel follows when it is certified
        if self._clock.finished:  # a change to a run that ended is seen by running it again
            self._start_again()

    def _certified(self, command: c.Certified) -> None:
        f = self.fleets[command.fleet]
        if command.scenario is not f.sim.scenario:
            return  # a later change is being certified
        self.fleets.publish(f, command.certificate)
        self._call(self.hooks.on_scenario, command.fleet, command.scenario, command.certificate,
                   False)  # fmt: skip

    def _apply_accepted(self, command: c.Apply) -> None:
        k, accepted = command.fleet, command.accepted
        f, request = self.fleets[k], accepted.request
        ended = self._clock.finished  # a change to a run that ended: run it again, with it
        old_n = f.sim.model.n
        if request.reset:
            f.sim.reset(accepted.scenario)
        else:
            f.sim.update(accepted.scenario)
        again = self.fleets.made_since(f, request)
        for change in again:
            if change.uav is None or change.uav < f.sim.model.n:
                f.sim.set_gains(change)
        self.fleets.answered(f, request, accepted.certificate, accepted.baseline)
        if again:
            self._workers[k].certify(f.sim.scenario)
        if request.reset or accepted.scenario.n != old_n:
            f.held = None
            # One clock: a fleet that restarts restarts them all, so they stay comparable.
            for other in self.fleets:
                if other is not f:
                    other.sim.reset()
            self._after_reset()
        else:
            f.recent.clear()  # a Result pairs its arrays with one scenario
        self._call(self.hooks.on_scenario, k, accepted.scenario, accepted.certificate,
                   request.reset)  # fmt: skip
        if ended:
            self._start_again()
        self._publish_frame()

    def _refuse(self, command: c.Refused) -> None:
        self.fleets.answered(self.fleets[command.fleet], command.request)
        self._report_rejected(command.message)

    def _call_function(self, command: c.Call) -> None:
        command.function(self.fleets[command.fleet].sim)

    def _reset_all(self) -> None:
        for f in self.fleets:
            f.sim.reset()
        self._after_reset()

    def _after_reset(self) -> None:
        self._error = None
        self._clock.restart()
        self._clock.finished = False
        for f in self.fleets:
            f.diverged = None
            f.history = PlotHistory(f.sim.model.n, window_samples(f.scenario.duration, self.dt))
            f.recent.clear(f.sim.model.n)
        self._publish_frame()
        self._call(self.hooks.on_plot, tuple(f.history for f in self.fleets))

    # ---- stepping ----------------------------------------------------------------------------
    def _advance(self, wall_elapsed: float, frame: float) -> None:
        """Step what ``wall_elapsed`` s of wall time owe, for at most one ``frame`` period."""
        deadline = time.monotonic() + frame
        clock = self._clock
        if not clock.running or self._halted():
            return
        clock.owe(wall_elapsed, frame)
        # Steps per call: all that is owed for a small fleet, about STEP_WORK UAV-steps for a
        # large one, so that the deadline is checked between calls.
        most = max(1, STEP_WORK // max(1, self.fleets[0].sim.model.n))
        while clock.debt >= self.dt and time.monotonic() < deadline:
            owed = clock.steps_owed(most)
            if not self._step(owed):
                return
            clock.stepped(owed)
        clock.caught_up(self.fleets[0].sim.t)

    def _step(self, count: int) -> bool:
        """``count`` clock ticks: every fleet steps dt each. False when the clock stopped.

        Each fleet's ticks are one compiled call that also takes the plot samples on the way
        (Simulation.step_sampled); they go one at a time while a UAV is held (it is put back
        after each), and stop at the end of the run."""
        per_sample = steps_per_sample(self.dt)
        clock, left = self._clock, count
        while left > 0:
            chunk = 1 if any(f.held is not None for f in self.fleets) else left
            if clock.stop_at_end:
                to_end = int(np.ceil((self._end_time() - self.fleets[0].sim.t) / self.dt - 1e-9))
                chunk = max(1, min(chunk, to_end))
            left -= chunk
            start = time.perf_counter()
            for f in self.fleets:
                try:
                    samples = f.sim.step_sampled(chunk, per_sample, self.steps_taken)
                except DivergenceError as exc:
                    self._keep(f, exc.samples)  # type: ignore[attr-defined]
                    title = fleet_title(f.spec, f.sim.scenario)
                    prefix = f"{title}: " if title else ""
                    f.diverged = (
                        f"{prefix}{_who(exc.uav)}diverged at t = {exc.t:.3f} s: {exc.reason}"
                    )
                    self._publish_status()
                    self._publish_frame()
                    return False
                self._keep(f, samples)
                if f.held is not None:
                    self._hold_now(f)
            clock.step_costs.append((time.perf_counter() - start) / chunk)
            self.steps_taken += chunk
            if clock.stop_at_end and self.fleets[0].sim.t >= self._end_time() - 1e-9:
                clock.finished = True
                self._publish_status()
                return False
        return True

    @staticmethod
    def _keep(f: Fleet, samples: Recording) -> None:
        """A fleet's plot and export samples."""
        f.history.add(samples)
        f.recent.add(samples)

    def _end_time(self) -> float:
        return self.fleets[0].sim.scenario.duration

    @staticmethod
    def _hold_now(f: Fleet) -> None:
        assert f.held is not None
        uav, position = f.held
        state = f.sim.state
        pos, vel = state.position.copy(), state.velocity.copy()
        pos[uav], vel[uav] = position, 0.0
        f.sim.set_state(replace(state, position=pos, velocity=vel))

    # ---- publishing ----------------------------------------------------------------------------
    def _publish_frame(self) -> None:
        snaps = tuple(
            snapshots.build(
                f.sim.scenario, f.sim.state, f.sim.evaluation, snapshots.links_of(f.sim)
            )
            for f in self.fleets
        )
        self._call(self.hooks.on_frame, snaps)
        self.frames_published += 1

    def _make_status(self) -> Status:
        clock = self._clock
        rtf = clock.real_time_factor()
        diverged = "; ".join(f.diverged for f in self.fleets if f.diverged) or None
        running = clock.running and not self._halted()
        return Status(
            t=self.fleets[0].sim.t,
            running=running,
            speed=clock.speed,
            real_time_factor=rtf if running else None,
            lagging=bool(running and rtf is not None and rtf < 0.9 * clock.speed),
            dt=self.dt,
            step_cost=clock.mean_step_cost(),
            diverged=diverged,
            error=self._error,
            finished=self._end_time() if clock.finished else None,
            fleets=len(self.fleets),
        )

    def _publish_status(self) -> None:
        status = self._make_status()
        with self.fleets.lock:
            self._status = status
        self._call(self.hooks.on_status, status)

    def _call(self, hook: Callable, *args: object) -> None:
        try:
            hook(*args)
        except Exception as exc:  # rendering problems must not stop the simulation
            self._error = f"display: {type(exc).__name__}: {exc}"


#: Which method of the session applies each kind of command.
_APPLY: dict[type, Callable[[Session, Any], None]] = {
    c.Run: Session._run,
    c.SetSpeed: Session._set_speed,
    c.StopAtEnd: Session._stop_at_end,
    c.StepOnce: Session._step_once,
    c.Reset: Session._reset,
    c.Kick: Session._kick,
    c.Hold: Session._hold,
    c.Release: Session._release,
    c.SetGains: Session._set_gains,
    c.Apply: Session._apply_accepted,
    c.Refused: Session._refuse,
    c.Certified: Session._certified,
    c.Call: Session._call_function,
}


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
    """The scenario of one fleet: ``scenario`` with the spec's gains and links."""
    if spec.communication is not None:
        base = scenario.model_dump(mode="json")
        draft = with_communication(base, spec.communication)
        if draft != base:
            scenario = validate(draft)
    if spec.alpha is None and spec.beta is None:
        return scenario
    return GainChange(alpha=spec.alpha, beta=spec.beta).apply(scenario)
