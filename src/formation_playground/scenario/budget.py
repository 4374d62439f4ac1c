"""What a run may cost, counted before it runs: its memory and its integrator steps.

Every path that runs a scenario goes through :func:`check_limits` before any array is made:
``simulate`` (so ``run``, ``check``, every sweep point, every Monte Carlo draw and the
playground's trade-off curve, which all run through it) and the stepping ``Simulation`` (the
inbox only: it has no duration). A refused run raises OutputTooLargeError or StepLimitError
(errors.BudgetError: bad input, exit 2 on the CLI, a "failed" row in a study) whose message
names the setting to change.

What is counted, from how the arrays are allocated:

- the results: one sample of every array per output time (model.recording), whatever the
  integrator;
- with messages over links (the hybrid integrator, engine/runs.py): the breakpoints, every
  broadcast, arrival and output time merged (runs.breakpoints builds them all before the run
  starts, about 100 bytes per event at its peak), and the inbox (links.inbox: per link what is
  held, per broadcast in flight what is on the air);
- the steps: RKMK4's fixed steps; the hybrid integrator's, at least one between two breakpoints
  and at most dt each, counted as it takes them (runs.hybrid_steps). DOP853's adaptive steps
  cannot be known before the run: run_adaptive stops it at the limit.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ..engine import runs
from ..errors import OutputTooLargeError, StepLimitError
from ..maths import links
from ..maths.jets import Array
from .scenario import Scenario

#: Floats stored per sample: 49 per UAV (ARRAYS: 3 + 3 + 9 + 3 + 9 + 1 + 3 + 3 + 3 + 3 + 9)
#: and 13 for t and the formation frame.
FLOATS_PER_UAV_SAMPLE, FLOATS_PER_SAMPLE = 49, 13
#: Peak bytes of runs.breakpoints per event (a broadcast, an arrival or an output time) before
#: they are merged: its sorts and merges hold several int64 and float64 copies at once
#: (measured: 72 to 106 bytes; tests/integration/test_limits.py checks the bound), and what the
#: hybrid run keeps afterwards (40 bytes per breakpoint) fits in it.
BREAKPOINT_BYTES = 128
#: Default limits of one run; raise them with simulate(max_output_bytes=..., max_steps=...),
#: the CLI's --max-output-gb / --max-steps, or FORMATION_PLAYGROUND_MAX_OUTPUT_GB.
MAX_OUTPUT_BYTES = 2 * 2**30
MAX_STEPS = 20_000_000
_GIB = 2**30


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


# ---- the sample times and the fixed steps (what simulate runs) ------------------------------
def _end(scenario: Scenario, duration: float | None) -> float:
    return scenario.duration if duration is None else float(duration)


def sample_times(scenario: Scenario, t_end: float) -> Array:
    """The output times of a run to ``t_end``: every output_dt, and t_end itself when it is
    not one of them."""
    count = round(t_end / scenario.output_dt)
    times = np.linspace(0.0, count * scenario.output_dt, count + 1)
    if times[-1] < t_end - 1e-12:
        times = np.append(times, t_end)
    return times


def last_sample_time(scenario: Scenario, t_end: float) -> float:
    """``sample_times(scenario, t_end)[-1]`` without making the array (linspace ends on its
    stop exactly)."""
    count = round(t_end / scenario.output_dt)
    last = count * scenario.output_dt
    return t_end if last < t_end - 1e-12 else last


def output_samples(scenario: Scenario, duration: float | None = None) -> int:
    """``len(sample_times(...))``, without making the array."""
    return int(np.ceil(_end(scenario, duration) / scenario.output_dt - 1e-9)) + 1


def fixed_steps(scenario: Scenario, last: float) -> tuple[int, float, int]:
    """RKMK4 steps per output sample, the step (dt reduced to divide output_dt) and their
    count to the last sample time ``last``."""
    per_sample = max(1, int(np.ceil(scenario.output_dt / scenario.integrator.dt - 1e-9)))
    dt = scenario.output_dt / per_sample
    return per_sample, dt, round(last / dt)


# ---- memory ------------------------------------------------------------------------------------
def output_bytes(scenario: Scenario, duration: float | None = None) -> int:
    """Memory the result arrays of a run need, bytes (the metrics need about 1/20 more)."""
    per_sample = scenario.n * FLOATS_PER_UAV_SAMPLE + FLOATS_PER_SAMPLE
    return 8 * per_sample * output_samples(scenario, duration)


def inbox_bytes(net: links.Network, n: int) -> int:
    """Memory of ``links.inbox(net, n)``, bytes: every array it allocates (all 8-byte)."""
    pairs = len(net.pairs)
    directed = 2 * pairs
    per_link = 18 + 1 + 18 + 1 + 6 + 6 + 6 + 4 * 6  # held, stamp, now, channel, the observer's
    on_air = net.in_flight * (18 * n + directed)  # outbox and accepted
    return 8 * (directed * per_link + pairs + on_air + 3 * links.LOG_SIZE + 1 + 4)


class Events(NamedTuple):
    """The events of a hybrid run before merging: what runs.breakpoints concatenates."""

    samples: int
    broadcasts: int
    arrivals: int

    @property
    def total(self) -> int:
        return self.samples + self.broadcasts + self.arrivals


def events(scenario: Scenario, net: links.Network, duration: float | None = None) -> Events:
    """The output times, broadcasts and arrivals of a run with messages, counted as
    runs.breakpoints makes them (to the last output time), without making them."""
    t_end = _end(scenario, duration)
    samples = output_samples(scenario, t_end)
    if net.continuous:
        return Events(samples, 0, 0)
    end = last_sample_time(scenario, t_end)
    broadcasts = int(np.floor(end / net.period + 1e-9)) + 1
    # arrivals k / rate + delay up to the end (one more at most: this is an upper bound)
    reach = end * (1 + 1e-12) + 1e-12 - net.delay
    arrivals = 0 if reach < 0 else min(broadcasts, int(np.floor(reach / net.period + 1e-9)) + 1)
    return Events(samples, broadcasts, arrivals)


class Cost(NamedTuple):
    """What a run needs, counted before it runs."""

    samples: int  # output samples
    output_bytes: int  # the results
    events: Events | None  # with messages over links: the hybrid run's events
    event_bytes: int  # runs.breakpoints at its peak
    inbox_bytes: int  # links.inbox
    steps: int | None  # RKMK4: exact; hybrid: an upper bound (see count_steps); None: DOP853

    @property
    def memory(self) -> int:
        return self.output_bytes + self.event_bytes + self.inbox_bytes


def cost(scenario: Scenario, duration: float | None = None) -> Cost:
    """The cost of a run of ``scenario`` (to ``duration``, default its own), in O(n + edges)
    time and memory whatever the run's length."""
    t_end = _end(scenario, duration)
    samples, results = output_samples(scenario, t_end), output_bytes(scenario, t_end)
    if scenario.messages_needed:
        net = scenario.network()
        ev = events(scenario, net, t_end)
        # every span between two breakpoints takes ceil(span / dt) steps, at least one; they
        # run to the last output time (which may be past t_end, by less than output_dt / 2)
        last = last_sample_time(scenario, t_end)
        bound = int(np.ceil(last / scenario.integrator.dt)) + ev.total
        return Cost(samples, results, ev, BREAKPOINT_BYTES * ev.total,
                    inbox_bytes(net, scenario.n), bound)  # fmt: skip
    if scenario.integrator.method == "rk4":
        steps = fixed_steps(scenario, last_sample_time(scenario, t_end))[2]
        return Cost(samples, results, None, 0, 0, steps)
    return Cost(samples, results, None, 0, 0, None)


def count_steps(scenario: Scenario, duration: float | None = None) -> int | None:
    """The integrator steps of a run, exactly as it will take them (None: DOP853, adaptive).
    With messages over links this makes the breakpoints (check the memory first)."""
    t_end = _end(scenario, duration)
    if scenario.messages_needed:
        bp = runs.breakpoints(scenario.network(), sample_times(scenario, t_end))
        return runs.hybrid_steps(bp.times, scenario.integrator.dt)
    return cost(scenario, t_end).steps


# ---- the checks ------------------------------------------------------------------------------
def check_limits(
    scenario: Scenario,
    duration: float | None = None,
    max_output_bytes: int | None = None,
    max_steps: int | None = None,
) -> Cost:
    """Refuse, before running, a run whose memory would exceed ``max_output_bytes`` or whose
    fixed-step integration (RKMK4, or the hybrid integrator with messages) would exceed
    ``max_steps``; the message says what to change. Returns the run's cost."""
    limit = default_max_output_bytes() if max_output_bytes is None else int(max_output_bytes)
    t_end = _end(scenario, duration)
    need = cost(scenario, t_end)
    if need.output_bytes > limit:
        per_sample = need.output_bytes / need.samples
        suggest = t_end * per_sample / (0.8 * limit)
        raise OutputTooLargeError(
            f"the results would need {need.output_bytes / _GIB:.3g} GiB ({need.samples}"
            f" samples of {scenario.n} UAVs), above the limit of {limit / _GIB:.3g} GiB: set "
            f"output_dt to {suggest:.2g} s or more (now {scenario.output_dt:g} s), shorten the "
            "duration, or raise the limit (--max-output-gb, or "
            "FORMATION_PLAYGROUND_MAX_OUTPUT_GB)"
        )
    if need.memory > limit:
        raise OutputTooLargeError(_memory_message(scenario, need, t_end, limit))
    steps_limit = MAX_STEPS if max_steps is None else int(max_steps)
    if need.steps is not None and need.steps > steps_limit:
        steps = need.steps if need.events is None else count_steps(scenario, t_end)
        assert steps is not None
        if steps > steps_limit:
            raise StepLimitError(_steps_message(scenario, need, steps, t_end, steps_limit))
    return need


def check_stepping(
    scenario: Scenario, net: links.Network | None = None, max_output_bytes: int | None = None
) -> None:
    """Refuse a scenario whose stepping (``Simulation``) would allocate an inbox above the
    memory limit: the stepping API keeps no results, but the message layer is allocated whole
    when it starts. ``net``: the scenario's network, if already made."""
    if not scenario.messages_needed:
        return
    limit = default_max_output_bytes() if max_output_bytes is None else int(max_output_bytes)
    need = inbox_bytes(scenario.network() if net is None else net, scenario.n)
    if need > limit:
        c = scenario.communication
        assert c is not None
        raise OutputTooLargeError(
            f"the message inbox would need {need / _GIB:.3g} GiB, above the limit of "
            f"{limit / _GIB:.3g} GiB: {_inbox_advice(c.rate, c.delay)}; or raise the limit "
            "(FORMATION_PLAYGROUND_MAX_OUTPUT_GB)"
        )


def _inbox_advice(rate: float | None, delay: float) -> str:
    if rate is None:
        return "link fewer pairs of UAVs (position_edges, velocity_edges)"
    return (
        f"lower communication.delay (now {delay:g} s) or communication.rate (now {rate:g} Hz; "
        f"about delay x rate = {delay * rate:.3g} broadcasts are on the air at once, each "
        "with every UAV's message), or link fewer pairs of UAVs"
    )


def _memory_message(scenario: Scenario, need: Cost, t_end: float, limit: int) -> str:
    c = scenario.communication
    assert c is not None and need.events is not None
    parts = (
        f"results {need.output_bytes / _GIB:.3g} GiB, message events "
        f"{need.event_bytes / _GIB:.3g} GiB, inbox {need.inbox_bytes / _GIB:.3g} GiB"
    )
    head = (
        f"the run would need {need.memory / _GIB:.3g} GiB ({parts}), above the limit of "
        f"{limit / _GIB:.3g} GiB: "
    )
    tail = "; or raise the limit (--max-output-gb, or FORMATION_PLAYGROUND_MAX_OUTPUT_GB)"
    if need.inbox_bytes >= need.event_bytes:
        return head + _inbox_advice(c.rate, c.delay) + tail
    ev = need.events
    if c.rate is None:
        events = f"its {ev.samples} output samples: raise output_dt or shorten the duration"
    else:
        events = (
            f"{ev.broadcasts} broadcasts and {ev.arrivals} arrivals at communication.rate = "
            f"{c.rate:g} Hz over {t_end:g} s and {ev.samples} output samples are each a "
            "breakpoint of the run: lower communication.rate, shorten the duration or raise "
            "output_dt"
        )
    return head + events + tail


def _steps_message(scenario: Scenario, need: Cost, steps: int, t_end: float, limit: int) -> str:
    dt = scenario.integrator.dt
    if need.events is None:
        return (
            f"method rk4 would take {steps:.3g} steps (duration {t_end:g} s / dt "
            f"{dt:g} s), above the limit of {limit:.3g}: raise integrator.dt, shorten the "
            "duration, use method dop853, or raise the limit (--max-steps)"
        )
    c = scenario.communication
    assert c is not None
    ev = need.events
    if c.rate is None:
        what = f"{ev.samples} output samples"
        change = f"raise integrator.dt (now {dt:g} s) or output_dt"
    else:
        what = (f"{ev.broadcasts} broadcasts, {ev.arrivals} arrivals and {ev.samples} output "
                "samples")  # fmt: skip
        change = (
            f"lower communication.rate (now {c.rate:g} Hz), raise integrator.dt (now {dt:g} s) "
            "or output_dt"
        )
    return (
        f"the run with messages would take {steps:.3g} steps of at most dt = {dt:g} s, at "
        f"least one between two of its events ({what} over {t_end:g} s), above the limit of "
        f"{limit:.3g}: {change}, shorten the duration, or raise the limit "
        "(--max-steps)"
    )
