"""A gain slider's way from the page's message to the running controller's Model, traced.

A real playground and a protocol tab. The tab's message is handled on viser's event loop (the
input check, the control's handler, the GainChange, the session's queue) and the command on the
session's thread (Simulation.set_gains, which replaces the Model's gain arrays). Both threads
are profiled while one α message goes through: the project functions on the way are counted,
and nothing on it may serialise the scenario, deep-copy it or sample its reference again; nor
may the session's thread when the new certificate comes back from the worker (the tab's
trade-off dot is asked for then).
"""

from __future__ import annotations

import asyncio
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import support
from formation_playground import load_preset
from formation_playground.app import viser_adapter
from formation_playground.app.server.playground import Playground

ROOT = Path(__file__).resolve().parents[2]
PROJECT = (str(ROOT / "src"), str(ROOT / "app"))
#: Work a gain change must not do: the scenario serialised or deep-copied, or its reference
#: sampled (validation and certification do that, off the path).
FORBIDDEN = {
    "BaseModel.model_dump", "BaseModel.model_dump_json", "deepcopy", "reference_extrema",
    "reference_thrust_per_mass", "certify", "Scenario.model_validate", "Scenario.model",
}  # fmt: skip
#: What the way may take: functions of the project (comprehensions and lambdas not counted)
#: and the files they are in, as measured (a failure lists them). The GainChange's own check
#: that no boolean stands for a number is two of them, in a file of its own (scenario/numbers.py).
MOST_FUNCTIONS, MOST_FILES = 29, 11


class Inline:
    """The panel's inbox, run on the thread that submits (so one thread holds the GUI half)."""

    def submit(self, f: Callable[..., Any], *args: Any) -> None:
        f(*args)

    def shutdown(self, **kwargs: Any) -> None:
        pass


def tracer(calls: list[tuple[str, str]], start: str, stop: str) -> Callable[..., Any]:
    """A profile function recording every call from ``start`` until ``stop`` returns."""
    state = {"on": False, "stopped": False}

    def profile(frame: Any, event: str, arg: Any) -> None:
        name = frame.f_code.co_qualname
        if event == "call":
            if name == start and not state["stopped"]:
                state["on"] = True
            if state["on"]:
                calls.append((frame.f_code.co_filename, name))
        elif event == "return" and name == stop and state["on"]:
            state["on"], state["stopped"] = False, True

    return profile


def test_a_gain_slider_reaches_the_model_by_a_short_path_that_copies_nothing() -> None:
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        client, view = support.open_tab(pg, 150)
        session = view.session
        support.wait_until(session.settled, "the tab's first edits applied", 60)
        view.panel.controls.inbox = Inline()
        gui, sim, certified = [], [], []  # viser's event loop; the session's thread, twice

        async def profile(function: Any) -> None:
            sys.setprofile(function)

        loop = viser_adapter.event_loop(pg.server)
        gui_tracer = tracer(gui, "check_gui_updates.<locals>.checked", "Session._put")
        asyncio.run_coroutine_threadsafe(profile(gui_tracer), loop).result(10)
        ready = threading.Event()
        to_model = tracer(sim, "Session._set_gains", "Simulation.set_gains")
        back = tracer(certified, "Session._certified", "Session._certified")

        def both(*args: Any) -> None:
            to_model(*args)
            back(*args)

        session.call(lambda s: (sys.setprofile(both), ready.set()))
        assert ready.wait(10)
        client.set_value(view.panel.gains.alpha_all, 2.5)
        support.wait_until(lambda: np.all(session.fleets[0].sim.model.alpha == 2.5), "α", 30)
        support.wait_until(lambda: certified, "the certificate back on the session's thread", 30)
        asyncio.run_coroutine_threadsafe(profile(None), loop).result(10)
        session.call(lambda s: sys.setprofile(None))
        client.close()
    finally:
        pg.close()

    assert gui and sim, "both halves were traced"
    names = {name for _, name in gui + sim + certified}
    assert not names & FORBIDDEN, names & FORBIDDEN
    ours = sorted(
        {(Path(f).relative_to(ROOT).as_posix(), name) for f, name in gui + sim
         if f.startswith(PROJECT) and "<" not in name.rsplit(".", 1)[-1]}
    )  # fmt: skip
    files = {f for f, _ in ours}
    listing = "\n".join(f"{f}: {name}" for f, name in ours)
    assert len(ours) <= MOST_FUNCTIONS and len(files) <= MOST_FILES, listing
