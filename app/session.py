"""One playground session: a Simulation stepped in its own thread, paced to wall time.

The sim thread owns the Simulation. Everything else (GUI callbacks, the validation worker)
talks to it through :meth:`Session.request`-style methods that only put commands on a queue;
the thread applies them before its next step. It calls the render hooks at fixed rates
independent of dt: ``on_frame`` (scene, ~30 Hz wall), ``on_plot`` (~10 Hz) and ``on_status``.
"""

from __future__ import annotations

import copy
import queue
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from formation_playground import Certificate, DivergenceError, Scenario, Simulation

from . import snapshot as snapshots
from .edits import Draft
from .history import PlotHistory
from .recent_run import RecentRun
from .validation import Accepted, CertificateCache, ScenarioWorker

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
#: Sim time between plot/npz samples (s); also sets the plot window (capacity x this).
SAMPLE_INTERVAL = 0.05
#: The real-time factor is measured over this much wall time (s).
RTF_WINDOW = 2.0
#: Backlog of sim time (in wall seconds of it) kept before the pacer gives up catching up.
MAX_BACKLOG = 0.25


@dataclass(frozen=True)
class Status:
    t: float
    running: bool
    speed: float
    real_time_factor: float | None  # measured sim s per wall s (None: not measured yet)
    lagging: bool  # the machine cannot keep up with the requested speed
    dt: float
    step_cost: float  # mean wall seconds per step, recent
    diverged: str | None = None  # what happened, when; None while healthy
    error: str | None = None  # an unexpected failure the loop survived

    def text(self) -> str:
        if self.diverged:
            return f"PAUSED: {self.diverged}. Press Reset."
        state = "running" if self.running else "paused"
        rtf = "–" if self.real_time_factor is None else f"{self.real_time_factor:.2f}×"
        line = f"t = {self.t:.2f} s · {state} · asked {self.speed:g}× · real-time factor {rtf}"
        if self.lagging:
            line += " ⚠ this machine cannot keep up: sim runs slower than asked"
        if self.error:
            line += f" · error: {self.error}"
        return line


@dataclass
class Hooks:
    """Listeners called from the sim thread (frame, plot, status) or the worker (scenario)."""

    on_frame: Callable[[snapshots.Snapshot], None] = lambda snap: None
    on_plot: Callable[[PlotHistory], None] = lambda history: None
    on_status: Callable[[Status], None] = lambda status: None
    on_scenario: Callable[[Scenario, Certificate, bool], None] = lambda s, c, r: None
    on_rejected: Callable[[str], None] = lambda message: None


@dataclass
class _Pacing:
    speed: float = 1.0
    running: bool = True
    debt: float = 0.0  # sim time owed to wall time
    samples: deque = field(default_factory=lambda: deque(maxlen=512))  # (wall, sim t)
    step_costs: deque = field(default_factory=lambda: deque(maxlen=200))


class Session:
    def __init__(
        self,
        scenario: Scenario,
        *,
        dt: float = 0.02,
        frame_hz: float = 30.0,
        plot_hz: float = 10.0,
        status_hz: float = 4.0,
        hooks: Hooks | None = None,
        running: bool = True,
        name: str = "session",
    ) -> None:
        self.hooks = hooks or Hooks()
        self.dt = dt
        self._frame_period, self._plot_period = 1.0 / frame_hz, 1.0 / plot_hz
        self._status_period = 1.0 / status_hz
        self._sim = Simulation(scenario, dt=dt)
        self._lock = threading.Lock()  # guards the draft and the published read-outs
        self._draft: Draft = scenario.model_dump(mode="json")
        self._scenario = scenario
        self._certificate = CertificateCache().certify(scenario)
        self._commands: queue.Queue[tuple] = queue.Queue()
        self._pacing = _Pacing(running=running)
        self._history = PlotHistory(scenario.n)
        self._recent = RecentRun(scenario.n)
        self._diverged: str | None = None
        self._error: str | None = None
        self._held: tuple[int, np.ndarray] | None = None
        self._stop = threading.Event()
        self._status = self._make_status()
        self.steps_taken = 0
        self.frames_published = 0
        self._worker = ScenarioWorker(self._accepted, self._rejected, name=f"{name}-worker")
        self._thread = threading.Thread(target=self._loop, name=f"{name}-sim", daemon=True)

    # ---- lifecycle ---------------------------------------------------------------------------
    def start(self) -> Session:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._commands.put(("wake",))
        self._worker.close()
        if self._thread.is_alive():
            self._thread.join(timeout=5)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # ---- reading (any thread) ------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        """The scenario the simulation runs (the last accepted draft)."""
        with self._lock:
            return self._scenario

    @property
    def certificate(self) -> Certificate:
        with self._lock:
            return self._certificate

    @property
    def status(self) -> Status:
        with self._lock:
            return self._status

    def draft(self) -> Draft:
        with self._lock:
            return copy.deepcopy(self._draft)

    def settled(self) -> bool:
        """No draft waiting for validation and no command waiting for the sim thread."""
        return self._worker.idle() and self._commands.unfinished_tasks == 0

    # ---- requests (any thread; they only queue work) -----------------------------------------
    def edit(self, change: Callable[[Draft], Draft]) -> None:
        """Apply a pure edit to the draft; the worker validates it and the sim picks it up."""
        with self._lock:
            try:
                self._draft = change(self._draft)
            except (ValueError, KeyError, IndexError, TypeError) as exc:
                self._report_rejected(str(exc))
                return
            draft = copy.deepcopy(self._draft)
        self._worker.submit(draft)

    def load(self, scenario: Scenario) -> None:
        """Replace every setting by ``scenario`` (a preset or file) and reset."""
        with self._lock:
            self._draft = scenario.model_dump(mode="json")
            draft = copy.deepcopy(self._draft)
        self._worker.submit(draft, reset=True)

    def pause(self) -> None:
        self._commands.put(("running", False))

    def resume(self) -> None:
        self._commands.put(("running", True))

    def step_once(self) -> None:
        self._commands.put(("step",))

    def reset(self) -> None:
        self._commands.put(("reset",))

    def set_speed(self, speed: float) -> None:
        self._commands.put(("speed", float(min(8.0, max(0.125, speed)))))

    def kick(self, uav: int, displacement: np.ndarray) -> None:
        self._commands.put(("kick", int(uav), np.asarray(displacement, dtype=float)))

    def hold(self, uav: int, position: np.ndarray) -> None:
        """Hold a UAV at ``position`` (a mouse drag) until :meth:`release`."""
        self._commands.put(("hold", int(uav), np.asarray(position, dtype=float)))

    def release(self) -> None:
        self._commands.put(("release",))

    def call(self, function: Callable[[Simulation], object]) -> None:
        """Run ``function(sim)`` on the sim thread (tests, exports that need the live state)."""
        self._commands.put(("call", function))

    def export_json(self) -> str:
        return self.scenario.to_json()

    def export_npz(self) -> bytes:
        done: queue.Queue = queue.Queue()
        self.call(lambda sim: done.put((sim.scenario, self._recent.copy())))
        scenario, ring = done.get(timeout=10)
        return ring.npz_bytes(scenario)

    # ---- worker callbacks ----------------------------------------------------------------------
    def _accepted(self, accepted: Accepted) -> None:
        self._commands.put(("apply", accepted))

    def _rejected(self, message: str) -> None:
        self._report_rejected(message)

    def _report_rejected(self, message: str) -> None:
        try:
            self.hooks.on_rejected(message)
        except Exception as exc:
            print(f"formation-playground: on_rejected failed: {exc!r}")

    # ---- the sim thread ------------------------------------------------------------------------
    def _loop(self) -> None:
        now = time.monotonic()
        last = now
        next_frame = next_plot = next_status = now
        try:  # show the initial state before the first (possibly slow, JIT-compiling) step
            self._publish_frame()
            self._publish_status()
        except Exception:
            traceback.print_exc()
        while not self._stop.is_set():
            try:
                self._drain_commands()
                now = time.monotonic()
                self._advance(now - last, deadline=now + self._frame_period)
                last = now
                now = time.monotonic()
                if now >= next_frame:
                    next_frame = max(next_frame + self._frame_period, now)
                    self._publish_frame()
                if now >= next_plot:
                    next_plot = max(next_plot + self._plot_period, now)
                    self._call(self.hooks.on_plot, self._history)
                if now >= next_status:
                    next_status = max(next_status + self._status_period, now)
                    self._publish_status()
                wait = min(next_frame, next_plot, next_status) - time.monotonic()
                if self._pacing.running and self._diverged is None:
                    owed = (self.dt - self._pacing.debt) / self._pacing.speed
                    wait = min(wait, owed)
                self._wait_for_command(max(0.0, wait))
            except Exception as exc:  # no input may kill the loop: pause and show it
                traceback.print_exc()
                self._pacing.running = False
                self._error = f"{type(exc).__name__}: {exc}"
                self._publish_status()
                self._wait_for_command(0.1)

    def _wait_for_command(self, timeout: float) -> None:
        try:
            item = self._commands.get(timeout=timeout)
        except queue.Empty:
            return
        self._apply(item)
        self._commands.task_done()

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
        sim, pacing = self._sim, self._pacing
        if kind == "running":
            pacing.running = bool(item[1])
            pacing.debt = 0.0
            pacing.samples.clear()
            if pacing.running:
                self._error = None
        elif kind == "speed":
            pacing.speed = item[1]
            pacing.samples.clear()
        elif kind == "step":
            pacing.running = False
            self._step(1)
        elif kind == "reset":
            sim.reset()
            self._after_reset()
        elif kind == "kick":
            sim.kick(item[1], item[2])
        elif kind == "hold":
            if 0 <= item[1] < sim.model.n:
                self._held = (item[1], item[2])
                self._hold_now()
        elif kind == "release":
            self._held = None
        elif kind == "apply":
            self._apply_scenario(item[1])
        elif kind == "call":
            item[1](sim)
        self._publish_status()

    def _apply_scenario(self, accepted: Accepted) -> None:
        old_n = self._sim.model.n
        if accepted.reset:
            self._sim.reset(accepted.scenario)
        else:
            self._sim.update(accepted.scenario)
        with self._lock:
            self._scenario, self._certificate = accepted.scenario, accepted.certificate
        if accepted.reset or accepted.scenario.n != old_n:
            self._held = None
            self._after_reset()
        else:
            self._recent.clear()  # a Result pairs its arrays with one scenario
        self._call(self.hooks.on_scenario, accepted.scenario, accepted.certificate, accepted.reset)
        self._publish_frame()

    def _after_reset(self) -> None:
        n = self._sim.model.n
        self._diverged = self._error = None
        self._pacing.debt = 0.0
        self._pacing.samples.clear()
        self._history = PlotHistory(n)
        self._recent.clear(n)
        self._publish_frame()

    def _advance(self, wall_elapsed: float, deadline: float) -> None:
        pacing = self._pacing
        if not pacing.running or self._diverged is not None:
            return
        pacing.debt += wall_elapsed * pacing.speed
        # Never build an unbounded backlog: beyond MAX_BACKLOG the sim simply runs slower than
        # asked, and the measured real-time factor (and the warning) says so.
        pacing.debt = min(pacing.debt, MAX_BACKLOG * pacing.speed + self.dt)
        while pacing.debt >= self.dt and time.monotonic() < deadline:
            if not self._step(1):
                return
            pacing.debt -= self.dt
        pacing.samples.append((time.monotonic(), self._sim.t))

    def _step(self, count: int) -> bool:
        sim = self._sim
        for _ in range(count):
            start = time.perf_counter()
            try:
                sim.step(1)
            except DivergenceError as exc:
                self._pacing.running = False
                self._diverged = f"{_who(exc.uav)}diverged at t = {exc.t:.3f} s: {exc.reason}"
                self._publish_status()
                self._publish_frame()
                return False
            self._pacing.step_costs.append(time.perf_counter() - start)
            self.steps_taken += 1
            if self._held is not None:
                self._hold_now()
            per_sample = max(1, round(SAMPLE_INTERVAL / self.dt))
            if self.steps_taken % per_sample == 0:
                ev = sim.evaluation
                self._history.add(snapshots.build(sim.scenario, sim.state, ev))
                self._recent.add(sim.state, ev)
        return True

    def _hold_now(self) -> None:
        assert self._held is not None
        uav, position = self._held
        state = self._sim.state
        pos, vel = state.position.copy(), state.velocity.copy()
        pos[uav], vel[uav] = position, 0.0
        self._sim.set_state(replace(state, position=pos, velocity=vel))

    def _publish_frame(self) -> None:
        snap = snapshots.build(self._sim.scenario, self._sim.state, self._sim.evaluation)
        self._call(self.hooks.on_frame, snap)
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
        lagging = bool(p.running and rtf is not None and rtf < 0.9 * p.speed)
        cost = float(np.mean(p.step_costs)) if p.step_costs else 0.0
        return Status(
            t=self._sim.t,
            running=p.running and self._diverged is None,
            speed=p.speed,
            real_time_factor=rtf if p.running else None,
            lagging=lagging,
            dt=self.dt,
            step_cost=cost,
            diverged=self._diverged,
            error=self._error,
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


def _who(uav: int) -> str:
    """ "UAV k " (1-based) for a divergence of one UAV, "" when no single UAV is at fault."""
    return f"UAV {uav + 1} " if uav >= 0 else ""
