"""Real-browser test: the notebook replay (``show(result)``) renders in chromium from a file,
as in an exported notebook, with no server of ours running."""

from __future__ import annotations

import time
from pathlib import Path

import support
from formation_playground import load_preset, simulate

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS


def test_the_inline_replay_draws_the_scene_and_its_time_slider(tmp_path: Path) -> None:
    support.require_chromium()
    from playwright.sync_api import sync_playwright

    from formation_playground.app.notebook import show

    result = simulate(load_preset("paper-social").model_copy(update={"duration": 3.0}))
    page_file = tmp_path / "notebook-output.html"
    page_file.write_text(f"<html><body>{show(result, height=480)._repr_html_()}</body></html>")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True, args=ARGS,
            viewport={"width": 1000, "height": 600},
        )  # fmt: skip
        try:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.goto(page_file.as_uri())
            deadline = time.monotonic() + 60
            while len(page.frames) < 2 and time.monotonic() < deadline:
                time.sleep(0.1)
            replay = page.frames[1]
            replay.locator("canvas").first.wait_for(timeout=60_000)
            # the replay's own player: a time slider, and a time field that advances as it plays
            replay.locator("[role=slider]").first.wait_for(state="attached", timeout=60_000)
            clock = replay.locator("input[type=text]").first
            first = float(clock.input_value() or 0)
            deadline = time.monotonic() + 30
            while float(clock.input_value() or 0) == first and time.monotonic() < deadline:
                time.sleep(0.2)
            assert float(clock.input_value() or 0) != first, "the replay does not play"
            page.screenshot(path=str(tmp_path / "notebook-replay.png"))
        finally:
            ctx.close()
