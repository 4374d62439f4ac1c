"""Real-browser test of the Communication folder: the range-wander preset in chromium, the
dropped link drawn red while UAV 5 is out of range, the folder switching the links, and a
screenshot (artifacts/ when PLAYGROUND_ARTIFACTS says so)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.engine import runs

pytestmark = pytest.mark.browser

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS
TIMEOUT = 90.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


def red_pixels(png: bytes) -> int:
    """Pixels of the dropped-link colour in a screenshot: (140, 0, 0) renders as about
    (209, 0, 7) (the scene is gamma-encoded); no UAV body has so little green."""
    import io

    from matplotlib.image import imread

    rgb = (imread(io.BytesIO(png), format="png")[..., :3] * 255).astype(int)
    return int(((rgb[..., 0] > 170) & (rgb[..., 1] < 12) & (rgb[..., 2] < 25)).sum())


def test_range_wander_in_a_real_browser(tmp_path: Path) -> None:
    support.require_chromium()

    artifacts = Path(os.environ.get("PLAYGROUND_ARTIFACTS", tmp_path))
    artifacts.mkdir(parents=True, exist_ok=True)
    pg = Playground(load_preset("range-wander"), port=0)
    try:
        with support.chromium(
            tmp_path / "profile", TIMEOUT, viewport={"width": 1400, "height": 900}
        ) as (ctx, page):
            page.goto(pg.url)
            page.wait_for_selector("canvas")
            page.get_by_role("button", name="Reset").wait_for()
            view = next(iter(wait_until(lambda: list(pg.views.values()), "a session")))
            session = view.session
            page.get_by_text("Communication", exact=True).first.click()
            # UAV 5's link is down from 1.85 s to 9.6 s of simulated time
            support.fly_to(session, 4.0, TIMEOUT)
            wait_until(
                lambda: "1 dropped" in view.panel.communication.live.content,
                f"live line ({view.panel.communication.live.content!r}, "
                f"{session.fleet_scenario(0).communication})",
                20,
            )
            assert "**disconnected**" in view.panel.communication.live.content
            wait_until(
                lambda: "disconnected now" in view.panel.guarantee.guarantee_md.content, "panel"
            )
            page.wait_for_timeout(1500)
            shot = page.screenshot(path=str(artifacts / "communication-range-wander.png"))
            dropped = red_pixels(shot)  # the dropped link UAV 4 - UAV 5 is drawn dark red
            assert dropped > 300
            box: list = []
            session.call(lambda sim: box.append(sim.link_states()[1]), 0)
            wait_until(lambda: box, "the link states")
            assert box[0].tolist() == [runs.LIVE] * 3 + [runs.DROPPED]
            # the folder: back to ideal links, the red link goes
            page.get_by_role("combobox", name="Links").click()
            page.get_by_role("option", name="ideal").click()
            wait_until(lambda: session.fleet_scenario(0).communication is None, "ideal links")
            page.get_by_role("button", name="Resume", exact=True).click()
            wait_until(lambda: view.panel.communication.live.content == "", "no live line")
            page.wait_for_timeout(1500)
            # only the frame's red x axis is left of that colour
            assert red_pixels(page.screenshot()) < dropped / 10
            ctx.close()
    finally:
        pg.close()
