"""The headless API: ``simulate(scenario) -> Result`` and the stepping ``Simulation``."""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from . import closed_loop, metrics
from .closed_loop import DivergenceError, evaluate
from .errors import OutputTooLargeError, StepLimitError, UsageError
from .gains import GainChange
from .guarantee import certify, disconnections
from .jets import Array
from .links import Inbox, Network
from .model import Evaluation, Model, Recording
from .model import evaluation as evaluation_arrays
from .model import recording as recording_arrays
from .scenario import Scenario
from .state import State

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .app.notebook import InlineReplay

#: Arrays of a Result, in the order they are written; the names are a public contract.
ARRAYS = (
    "t",
    "position",
    "velocity",
    "attitude",
    "angular_velocity",
    "attitude_error",
    "thrust",
    "torque",
    "p_e",
    "v_e",
    "reference_position",
    "reference_attitude",
    "formation_position",
    "formation_attitude",
)


@dataclass
class Result:
    """Arrays over time (T samples, n UAVs) and the run's metrics.

    t (T,); position, velocity (inertial), angular_velocity (body), p_e, v_e,
    reference_position: (T, n, 3); attitude, attitude_error (R~ of (19)), reference_attitude:
    (T, n, 3, 3); thrust (T, n); torque (T, n, 3); formation_position (T, 3);
    formation_attitude (T, 3, 3).
    """

    scenario: Scenario
    t: Array
    position: Array
    velocity: Array
    attitude: Array
    angular_velocity: Array
    attitude_error: Array
    thrust: Array
    torque: Array
    p_e: Array
    v_e: Array
    reference_position: Array
    reference_attitude: Array
    formation_position: Array
    formation_attitude: Array
    metrics: metrics.Metrics
    stats: dict[str, float] = field(default_factory=dict)

    def arrays(self) -> dict[str, Array]:
        return {name: getattr(self, name) for name in ARRAYS}

    def plot(self) -> Figure:
        """|p_e,i|, the formation disagreement, f_i with its Proposition 15 floors and the
        attitude error angle of R~ over time, as a matplotlib Figure (a notebook shows it
        inline; ``.savefig(path)`` writes it)."""
        from .study.figures import displayable, run_figure

        return displayable(run_figure(self))

    def show(self, height: int = 520) -> InlineReplay:
        """The interactive 3D replay of this run, inline in a notebook (no server needed); the
        playground's scene draws it (``formation_playground.app.notebook``)."""
        from .app.notebook import show

        return show(self, height=height)

    def save(self, path: str | Path) -> Path:
        """Write an npz with every array, plus ``scenario`` and ``metrics`` as JSON strings.

        The file appears atomically: it is written to a temporary file next to ``path`` and
        renamed, so an interrupted save never leaves a half file.
        """
        from . import files

        path = Path(path)
        with files.atomic_write(path, what="npz") as fh:
            _savez_compressed(
                fh,
                scenario=np.array(self.scenario.to_json()),
                metrics=np.array(json.dumps(self.metrics.to_dict())),
                **self.arrays(),
            )
        return path


def _savez_compressed(fh: BinaryIO, **arrays: Array) -> None:
    """np.savez_compressed with the fastest deflate level (1): the same npz format, half the
    time for a few percent more bytes (it is most of the CLI's time after a run)."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, value in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


class Recorder:
    """Collects (state, evaluation) samples and turns them into a Result."""

    def __init__(self) -> None:
        self.rows: dict[str, list[Array]] = {name: [] for name in ARRAYS}

    def add(self, s: State, ev: Evaluation) -> None:
        c, ref, frame = ev.control, ev.reference, ev.frame
        values = {
            "t": np.float64(s.t),
            "position": s.position,
            "velocity": s.velocity,
            "attitude": s.attitude,
            "angular_velocity": s.angular_velocity,
            "attitude_error": c.attitude_error,
            "thrust": c.thrust,
            "torque": c.torque,
            "p_e": c.p_e,
            "v_e": c.v_e,
            "reference_position": ref.position,
            "reference_attitude": ref.attitude,
            "formation_position": frame.position[0],
            "formation_attitude": frame.rotation[0],
        }
        for name, value in values.items():
            self.rows[name].append(np.array(value, dtype=float))

    def __len__(self) -> int:
        return len(self.rows["t"])

    def arrays(self) -> dict[str, Array]:
        return {name: np.stack(rows) for name, rows in self.rows.items()}

    def recording(self, n: int) -> Recording:
        """The samples as a Recording (no samples: rows of zero length for ``n`` UAVs)."""
        if not len(self):
            return recording_arrays(0, n)
        return Recording(**self.arrays())

    def result(self, scenario: Scenario, stats: dict[str, float] | None = None) -> Result:
        """The Result of the recorded samples, with metrics computed over them."""
        return _result(scenario, self.arrays(), stats)


def _check_finite(arrays: dict[str, Array]) -> None:
    """A last guard: an overflow the divergence checks did not see is a divergence too, never a
    result with NaN or infinity in it."""
    t = arrays["t"]
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            bad = ~np.isfinite(a).reshape(len(t), -1)
            row = int(np.argmax(bad.any(axis=1)))
            uav = -1
            if (
                a.ndim >= 2
                and a.shape[1] == arrays["position"].shape[1]
                and name
                not in (
                    "formation_position",
                    "formation_attitude",
                )
            ):
                uav = int(np.argmax(~np.isfinite(a[row]).reshape(a.shape[1], -1).all(axis=1)))
            raise DivergenceError(float(t[row]), uav, f"{name} is not finite (overflow)")


def _result(scenario: Scenario, arrays: dict[str, Array], stats: dict[str, float] | None) -> Result:
    """A Result from arrays named as ARRAYS, with metrics computed over them."""
    _check_finite(arrays)
    cert = certify(scenario)
    m = metrics.compute(
        arrays["t"],
        arrays["p_e"],
        arrays["thrust"],
        cert.epsilon,
        scenario.metrics.formation_tolerance,
        scenario.metrics.tracking_tolerance,
    )
    return Result(scenario=scenario, metrics=m, stats=stats or {}, **arrays)


#: Floats stored per sample: 49 per UAV (ARRAYS: 3 + 3 + 9 + 3 + 9 + 1 + 3 + 3 + 3 + 3 + 9)
#: and 13 for t and the formation frame.
FLOATS_PER_UAV_SAMPLE, FLOATS_PER_SAMPLE = 49, 13
#: Default limits of one run; raise them with simulate(max_output_bytes=..., max_steps=...),
#: the CLI's --max-output-gb / --max-steps, or FORMATION_PLAYGROUND_MAX_OUTPUT_GB.
MAX_OUTPUT_BYTES = 2 * 2**30
MAX_STEPS = 20_000_000


def default_max_output_bytes() -> int:
    text = os.environ.get("FORMATION_PLAYGROUND_MAX_OUTPUT_GB")
    try:
        value = float(text) if text else None
    except ValueError:
        value = None
    return (
        int(value * 2**30)
        if value is not None and np.isfinite(value) and value > 0
        else (MAX_OUTPUT_BYTES)
    )


def output_samples(scenario: Scenario, duration: float | None = None) -> int:
    t_end = scenario.duration if duration is None else float(duration)
    return int(np.ceil(t_end / scenario.output_dt - 1e-9)) + 1


def output_bytes(scenario: Scenario, duration: float | None = None) -> int:
    """Memory the result arrays of a run need, bytes (the metrics need about 1/20 more)."""
    per_sample = scenario.n * FLOATS_PER_UAV_SAMPLE + FLOATS_PER_SAMPLE
    return 8 * per_sample * output_samples(scenario, duration)


def check_limits(
    scenario: Scenario,
    duration: float | None = None,
    max_output_bytes: int | None = None,
    max_steps: int | None = None,
) -> None:
    """Refuse, before running, a run whose results would exceed ``max_output_bytes`` or whose
    fixed-step integration would exceed ``max_steps``; the message says what to change."""
    limit = default_max_output_bytes() if max_output_bytes is None else int(max_output_bytes)
    need = output_bytes(scenario, duration)
    if need > limit:
        t_end = scenario.duration if duration is None else float(duration)
        per_sample = need / output_samples(scenario, duration)
        suggest = t_end * per_sample / (0.8 * limit)
        raise OutputTooLargeError(
            f"the results would need {need / 2**30:.3g} GiB ({output_samples(scenario, duration)}"
            f" samples of {scenario.n} UAVs), above the limit of {limit / 2**30:.3g} GiB: set "
            f"output_dt to {suggest:.2g} s or more (now {scenario.output_dt:g} s), shorten the "
            "duration, or raise the limit (--max-output-gb, or "
            "FORMATION_PLAYGROUND_MAX_OUTPUT_GB)"
        )
    steps_limit = MAX_STEPS if max_steps is None else int(max_steps)
    if scenario.integrator.method == "rk4":
        t_end = scenario.duration if duration is None else float(duration)
        steps = int(np.ceil(t_end / scenario.integrator.dt))
        if steps > steps_limit:
            raise StepLimitError(
                f"method rk4 would take {steps:.3g} steps (duration {t_end:g} s / dt "
                f"{scenario.integrator.dt:g} s), above the limit of {steps_limit:.3g}: raise "
                "integrator.dt, shorten the duration, use method dop853, or raise the limit "
                "(--max-steps)"
            )


def simulate(
    scenario: Scenario,
    duration: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    *,
    max_output_bytes: int | None = None,
    max_steps: int | None = None,
) -> Result:
    """Run ``scenario`` headless and return its Result.

    ``progress(t, t_end)`` is called as the run advances. A diverging run raises
    :class:`DivergenceError` (with the time and the UAV); it never returns non-finite arrays.
    A run whose results would exceed ``max_output_bytes`` (default 2 GiB) raises
    OutputTooLargeError before it starts; one that needs more than ``max_steps`` integrator
    steps (default 2e7) raises StepLimitError (before it starts for rk4).
    """
    t_end = scenario.duration if duration is None else float(duration)
    if not (np.isfinite(t_end) and t_end > 0):
        raise UsageError(f"duration must be a positive finite number, not {t_end}")
    check_limits(scenario, t_end, max_output_bytes, max_steps)
    steps_limit = MAX_STEPS if max_steps is None else int(max_steps)
    model = scenario.model()
    state = scenario.initial_state(model)
    count = round(t_end / scenario.output_dt)
    times = np.linspace(0.0, count * scenario.output_dt, count + 1)
    if times[-1] < t_end - 1e-12:
        times = np.append(times, t_end)
    spec = scenario.integrator
    report = None if progress is None else (lambda t: progress(t, t_end))
    if scenario.messages_needed:
        rec, stats, box = closed_loop.run_hybrid(
            model, scenario.network(model), state, times, spec.dt, report
        )
        gaps = disconnections(scenario, box.log[: min(box.log_count[0], len(box.log))], t_end)
        stats["disconnections"] = len(gaps)
        stats["disconnected_time"] = float(sum(t1 - t0 for t0, t1 in gaps))
    elif spec.method == "dop853":
        rec, stats, error = closed_loop.run_adaptive(
            model, state, times, spec.rtol, spec.atol, report, steps_limit
        )
        if error is not None:
            raise error
    else:
        per_sample, dt, steps = _fixed_steps(scenario, times)
        rec = closed_loop.run_fixed(model, state, dt, steps, per_sample, report)
        stats = {"steps": steps, "evaluations": 4 * steps, "dt": dt}
    return _result(scenario, rec._asdict(), stats)


def _fixed_steps(scenario: Scenario, times: Array) -> tuple[int, float, int]:
    """RKMK4 steps per output sample, the step (dt reduced to divide output_dt), the count."""
    per_sample = max(1, int(np.ceil(scenario.output_dt / scenario.integrator.dt - 1e-9)))
    dt = scenario.output_dt / per_sample
    return per_sample, dt, round(times[-1] / dt)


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
            self._links = net, closed_loop.start_inbox(self._model, net, self._state)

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
                self._evaluation = closed_loop.evaluate_received(self._model, net, box, self._state)
        return self._evaluation

    @property
    def network(self) -> Network | None:
        """The communication settings when the links are not ideal (None: ideal)."""
        return None if self._links is None else self._links[0]

    def link_states(self) -> tuple[Array, Array]:
        """(pairs (P, 2) of UAV indices, state per pair: closed_loop.LIVE, STALE or DROPPED)
        now; for ideal links the scenario's edges, all live."""
        if self._links is None:
            net = self._scenario.network(self._model)
            return net.pairs, np.zeros(len(net.pairs), dtype=np.int64)
        net, box = self._links
        return net.pairs, closed_loop.link_states(net, box, self.t)

    def live_graph_connected(self) -> bool:
        """Whether the live graphs A and B are both connected now (range-limited links)."""
        from .guarantee import live_connectivity

        states = self.link_states()[1]
        return all(live_connectivity(self._scenario, states != closed_loop.DROPPED))

    # ---- stepping --------------------------------------------------------------------------
    def step(self, steps: int = 1) -> State:
        """Advance ``steps`` RKMK4 steps of ``dt``. Raises DivergenceError and keeps the last
        good state if the run leaves the controller's domain."""
        try:
            if self._links is None:
                self._state = closed_loop.step(
                    self._model, self._state, self.dt, steps, self._work()
                )
            else:
                net, box = self._links
                self._state = closed_loop.advance_hybrid(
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
            self._state, samples = closed_loop.step_sampled(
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
