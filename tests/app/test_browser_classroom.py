"""Real-browser test of a background tab: the page tells the server when it is
hidden, the server then draws nothing for it, and drawing resumes when it comes back. The two
reporting buttons are hidden by the page's script."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.app.tab.visibility import HIDDEN_LABEL

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS
TIMEOUT = 90.0
SET_VISIBILITY = """(state) => {
  Object.defineProperty(document, "visibilityState", {value: state, configurable: true});
  document.dispatchEvent(new Event("visibilitychange"));
}"""


@pytest.mark.browser
def test_a_background_tab_gets_no_frames_until_it_comes_back(tmp_path: Path) -> None:
    support.require_chromium()

    pg = Playground(load_preset("paper-social"), port=0)
    try:
        with support.chromium(tmp_path / "profile", TIMEOUT) as (ctx, page):
            page.goto(pg.url)
            page.get_by_role("button", name="Reset").wait_for()
            view = support.wait_until(lambda: next(iter(pg.views.values()), None),
                                      "a session for the tab", TIMEOUT)  # fmt: skip
            support.wait_until(lambda: view.session.frames_published > 10, "frames", TIMEOUT)
            hidden_button = page.get_by_role("button", name=HIDDEN_LABEL, exact=True)
            support.wait_until(lambda: not hidden_button.is_visible(), "the buttons hidden", 30)
            page.evaluate(SET_VISIBILITY, "hidden")
            support.wait_until(lambda: view.hidden, "the server told the tab is hidden", 30)
            time.sleep(0.5)  # a frame already on its way
            frames, t = view.session.frames_published, view.session.sim_time
            time.sleep(2.0)
            assert view.session.frames_published == frames  # nothing drawn for it
            assert view.session.sim_time > t + 1.0  # while its simulation runs on
            page.evaluate(SET_VISIBILITY, "visible")
            support.wait_until(lambda: not view.hidden, "the tab back", 30)
            support.wait_until(lambda: view.session.frames_published > frames + 10,
                               "frames again", 30)  # fmt: skip
            ctx.close()
    finally:
        pg.close()


@pytest.mark.browser
def test_two_tabs_through_the_front_of_two_workers_each_get_a_live_page(tmp_path: Path) -> None:
    """``serve --workers``' front passes a real browser's page, assets and WebSocket to the
    workers unchanged: two tabs, one on each worker, each with a running simulation."""
    support.require_chromium()
    pair = support.BehindAFront()
    try:
        with support.chromium(tmp_path / "profile", TIMEOUT) as (ctx, page):
            second = ctx.new_page()
            for p in (page, second):
                p.goto(pair.url)
                p.get_by_role("button", name="Reset").wait_for()
            support.wait_until(lambda: all(len(pg.views) == 1 for pg in pair.workers),
                               "one session on each worker", TIMEOUT)  # fmt: skip
            views = [next(iter(pg.views.values())) for pg in pair.workers]
            support.wait_until(lambda: all(v.session.frames_published > 30 for v in views),
                               "frames for both tabs", TIMEOUT)  # fmt: skip
            # the browser draws what it gets: a pause pressed in one tab stops its worker's
            # simulation only
            page.get_by_role("button", name="Pause").click()
            paused = support.wait_until(
                lambda: next((v for v in views if not v.session.status.running), None),
                "one simulation paused", 30,
            )  # fmt: skip
            other = next(v for v in views if v is not paused)
            t = other.session.sim_time
            support.wait_until(lambda: other.session.sim_time > t + 1.0, "the other runs on", 30)
            ctx.close()
    finally:
        pair.close()
