"""The headless API: ``simulate(scenario) -> Result`` and the stepping ``Simulation``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .engine import runs
from .engine.runs import evaluate
from .engine.state import State
from .errors import DivergenceError, UsageError
from .maths.jets import Array
from .maths.links import Inbox, Network
from .maths.model import Evaluation, Model, Recording
from .maths.model import evaluation as evaluation_arrays
from .results.result import Recorder, Result, result_of
from .scenario.budget import MAX_STEPS, check_limits, check_stepping, fixed_steps, sample_times
from .scenario.gains import GainChange
from .scenario.guarantee import Certificate, disconnections
from .scenario.scenario import Scenario


def simulate(
    scenario: Scenario,
    duration: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    *,
    max_output_bytes: int | None = None,
    max_steps: int | None = None,
    certificate: Certificate | None = None,
) -> Result:
    """Run ``scenario`` headless and return its Result.

    ``progress(t, t_end)`` is called as the run advances. A diverging run raises
    :class:`DivergenceError` (with the time and the UAV); it never returns non-finite arrays.
    A run whose results would exceed ``max_output_bytes`` (default 2 GiB) raises
    OutputTooLargeError before it starts (with messages over links: its results, its events
    and its inbox); one that needs more than ``max_steps`` integrator steps (default 2e7)
    raises StepLimitError: before it starts for rk4 and for runs with messages; DOP853's
    adaptive steps cannot be counted before, so it is stopped at the limit. ``certificate``:
    the scenario's (``certify``), if already known: the metrics' thrust floors come from it.
    """
    t_end = scenario.duration if duration is None else float(duration)
    if not (np.isfinite(t_end) and t_end > 0):
        raise UsageError(f"duration must be a positive finite number, not {t_end}")
    check_limits(scenario, t_end, max_output_bytes, max_steps)
    steps_limit = MAX_STEPS if max_steps is None else int(max_steps)
    model = scenario.model()
    state = scenario.initial_state(model)
    times = sample_times(scenario, t_end)
    spec = scenario.integrator
    report = None if progress is None else (lambda t: progress(t, t_end))
    if scenario.messages_needed:
        rec, stats, box = runs.run_hybrid(
            model, scenario.network(model), state, times, spec.dt, report
        )
        gaps = disconnections(scenario, box.log[: min(box.log_count[0], len(box.log))], t_end)
        stats["disconnections"] = len(gaps)
        stats["disconnected_time"] = float(sum(t1 - t0 for t0, t1 in gaps))
    elif spec.method == "dop853":
        rec, stats, error = runs.run_adaptive(
            model, state, times, spec.rtol, spec.atol, report, steps_limit
        )
        if error is not None:
            raise error
    else:
        per_sample, dt, steps = fixed_steps(scenario, times[-1])
        rec = runs.run_fixed(model, state, dt, steps, per_sample, report)
        stats = {"steps": steps, "evaluations": 4 * steps, "dt": dt}
    return result_of(scenario, rec._asdict(), stats, certificate)


class Simulation:
    """A closed loop you step in real time: read its state, change its parameters while it runs.

    Parameters change through a new, validated :class:`Scenario` (``update``), so the GUI, the
    CLI and files share one validation. The state is kept across ``update`` when the number of
    UAVs is unchanged.
    """

    def __init__(self, scenario: Scenario, dt: float = 0.002) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number, not {dt}")
        self.dt = dt
        self._scenario = scenario
        self._model = scenario.model()
        self._state = scenario.initial_state(self._model)
        self._evaluation: Evaluation | None = None
        self._scratch: Evaluation | None = None  # the stepping's work arrays, kept between calls
        self._links: tuple[Network, Inbox] | None = None
        self._start_links()

    def _start_links(self) -> None:
        """The message layer when the scenario's links are not ideal (links.py), else None."""
        self._links = None
        if self._scenario.messages_needed:
            net = self._scenario.network(self._model)
            check_stepping(self._scenario, net)  # the inbox is allocated whole: too large, refused
            self._links = net, runs.start_inbox(self._model, net, self._state)

    # ---- reading ---------------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def model(self) -> Model:
        return self._model

    @property
    def state(self) -> State:
        return self._state

    @property
    def t(self) -> float:
        return self._state.t

    @property
    def evaluation(self) -> Evaluation:
        """Reference, controller signals and rates at the current state."""
        if self._evaluation is None:
            if self._links is None:
                self._evaluation = evaluate(self._model, self._state)
            else:
                net, box = self._links
                self._evaluation = runs.evaluate_received(self._model, net, box, self._state)
        return self._evaluation

    @property
    def network(self) -> Network | None:
        """The communication settings when the links are not ideal (None: ideal)."""
        return None if self._links is None else self._links[0]

    def link_states(self) -> tuple[Array, Array]:
        """(pairs (P, 2) of UAV indices, state per pair: LIVE, STALE or DROPPED)
        now; for ideal links the scenario's edges, all live."""
        if self._links is None:
            net = self._scenario.network(self._model)
            return net.pairs, np.zeros(len(net.pairs), dtype=np.int64)
        net, box = self._links
        return net.pairs, runs.link_states(net, box, self.t)

    def live_graph_connected(self) -> bool:
        """Whether the live graphs A and B are both connected now (range-limited links)."""
        from .scenario.guarantee import live_connectivity

        states = self.link_states()[1]
        return all(live_connectivity(self._scenario, states != runs.DROPPED))

    # ---- stepping --------------------------------------------------------------------------
    def step(self, steps: int = 1) -> State:
        """Advance ``steps`` RKMK4 steps of ``dt``. Raises DivergenceError and keeps the last
        good state if the run leaves the controller's domain."""
        try:
            if self._links is None:
                self._state = runs.step(self._model, self._state, self.dt, steps, self._work())
            else:
                net, box = self._links
                self._state = runs.advance_hybrid(
                    self._model, net, box, self._state, self.dt, steps
                )
        except DivergenceError as exc:
            self._state = exc.state  # type: ignore[attr-defined]
            raise
        finally:
            self._evaluation = None
        return self._state

    def step_sampled(self, steps: int, every: int, phase: int = 0) -> Recording:
        """``steps`` steps as :meth:`step`, and the samples taken on the way: the state after
        step j (1 <= j <= steps) with its evaluation whenever (phase + j) % every == 0, as
        the rows of a Recording (its fields are named as ``ARRAYS``). With ideal links it is
        one compiled call (the playground samples its plots so). A DivergenceError keeps the
        last good state, as :meth:`step`, and carries the samples before it as
        ``exc.samples``."""
        if self._links is not None:
            return self._step_sampled_by_parts(steps, every, phase)
        try:
            self._state, samples = runs.step_sampled(
                self._model, self._state, self.dt, steps, phase, every, self._work()
            )
        except DivergenceError as exc:
            self._state = exc.state  # type: ignore[attr-defined]
            raise
        finally:
            self._evaluation = None
        return samples

    def _step_sampled_by_parts(self, steps: int, every: int, phase: int) -> Recording:
        """step_sampled with links: steps up to each sample instant, then the sample."""
        rows, done = Recorder(), 0
        try:
            while done < steps:
                to_sample = steps - done if every <= 0 else every - (phase + done) % every
                chunk = min(to_sample, steps - done)
                self.step(chunk)
                done += chunk
                if every > 0 and (phase + done) % every == 0:
                    rows.add(self._state, self.evaluation)
        except DivergenceError as exc:
            exc.samples = rows.recording(self._model.n)  # type: ignore[attr-defined]
            raise
        return rows.recording(self._model.n)

    def _work(self) -> Evaluation:
        """The stepping's work arrays, kept between calls (allocating them costs as much as a
        step at n = 5)."""
        n = self._model.n
        if self._scratch is None or len(self._scratch.control.thrust) != n:
            self._scratch = evaluation_arrays(n)
        return self._scratch

    # ---- changing ----------------------------------------------------------------------------
    def update(self, scenario: Scenario) -> None:
        """Take new parameters from ``scenario``; keep the state if the UAV count is the same."""
        model = scenario.model()
        if scenario.n != self._scenario.n:
            self._state = scenario.initial_state(model)
        links_changed = (scenario.communication, scenario.position_edges,
                         scenario.velocity_edges) != (self._scenario.communication,
                         self._scenario.position_edges, self._scenario.velocity_edges)  # fmt: skip
        self._scenario, self._model, self._evaluation = scenario, model, None
        if links_changed or scenario.n != len(self._state.position) or self._links is None:
            self._start_links()  # what the UAVs knew is kept only while the links stay

    def set_gains(self, change: GainChange) -> None:
        """Change gains mid-run, as a slider does: the state, the reference and every other
        Model array are kept; only the arrays of the changed gains are rebuilt."""
        scenario = change.apply(self._scenario)
        m = self._model
        arrays = scenario.gain_arrays(
            len(m.position_edges), len(m.velocity_edges), change.model_fields_changed()
        )
        self._scenario, self._model = scenario, m._replace(**arrays)
        self._evaluation = None

    def reset(self, scenario: Scenario | None = None) -> None:
        """Back to t = 0 and the scenario's initial state (optionally a new scenario)."""
        if scenario is not None:
            self._scenario = scenario
            self._model = scenario.model()
        self._state = self._scenario.initial_state(self._model)
        self._evaluation = None
        self._start_links()

    def set_state(self, state: State) -> None:
        if state.n != self._model.n:
            raise ValueError(f"state has {state.n} UAVs, the scenario {self._model.n}")
        for name in ("position", "velocity", "attitude", "angular_velocity"):
            if not np.isfinite(getattr(state, name)).all():
                raise ValueError(f"state.{name} is not finite")
        self._state, self._evaluation = state, None

    def kick(self, uav: int, displacement: Array) -> None:
        """Displace one UAV's position by ``displacement`` (m, inertial)."""
        if not 0 <= uav < self._model.n:
            raise IndexError(f"no UAV {uav + 1} (there are {self._model.n})")
        d = np.asarray(displacement, dtype=float)
        if d.shape != (3,) or not np.isfinite(d).all():
            raise ValueError(f"a kick is three finite numbers (m), not {displacement!r:.60}")
        pos = self._state.position.copy()
        pos[uav] += d
        self.set_state(self._state.replace(position=pos))
