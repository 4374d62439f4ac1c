"""What a run may cost, checked before it runs: the memory of its results and its steps."""

from __future__ import annotations

import os

import numpy as np

from ..errors import OutputTooLargeError, StepLimitError
from .scenario import Scenario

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
