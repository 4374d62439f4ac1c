"""Wall time a session's thread spends stepping, drawing frames, plots and the status line.

These run one after the other on the session's thread, so their sum is that thread's busy
time (waiting for the GIL included: under load the shares say where the contention is).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from formation_playground.app.session.session import Hooks

PARTS = ("step", "frame", "plot", "status")


def instrument(session: Any, spent: dict[str, float] | None = None) -> dict[str, float]:
    """Wrap the session's step and hooks; ``spent`` (seconds per part) grows as it runs."""
    spent = spent if spent is not None else dict.fromkeys(PARTS, 0.0)

    def timed(key: str, fn: Callable) -> Callable:
        def run(*args: object) -> object:
            start = time.perf_counter()
            try:
                return fn(*args)
            finally:
                spent[key] += time.perf_counter() - start

        return run

    session._step = timed("step", session._step)
    h = session.hooks
    session.hooks = Hooks(
        on_frame=timed("frame", h.on_frame), on_plot=timed("plot", h.on_plot),
        on_status=timed("status", h.on_status), on_scenario=h.on_scenario,
        on_rejected=h.on_rejected, frame_wanted=h.frame_wanted,
    )  # fmt: skip
    return spent
