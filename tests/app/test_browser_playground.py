"""Real-browser test: Debian's chromium driven by Playwright against a live Playground.

It moves the alpha slider, toggles an edge, switches preset and presses reset, and checks the
server-side simulation after each; then opens a second tab and checks it has its own session.
The screenshot goes to the test's artifact directory (artifacts/ when PLAYGROUND_ARTIFACTS
says so), never into docs/: ``python scripts/docs_screenshots.py`` regenerates those.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground

pytestmark = pytest.mark.browser

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS
TIMEOUT = 90.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


def new_view(pg: Playground, before: set[int]):
    ids = wait_until(lambda: set(pg.views) - before, "a session for the new tab")
    return pg.views[next(iter(ids))]  # type: ignore[arg-type]


def tidy_for_screenshot(page) -> None:
    """Best effort: close the software-WebGL toast, fold the long Gains and Graphs folders."""
    try:
        toast = page.locator(".mantine-Notification-root button")
        if toast.count():
            toast.first.click(timeout=3000)
        for name in ("Gains", "Graphs"):
            page.get_by_text(name, exact=True).first.click(timeout=3000)
        page.get_by_text("Plots", exact=True).first.scroll_into_view_if_needed(timeout=3000)
    except Exception as exc:  # cosmetic only: never fail the test on it
        print(f"screenshot tidy-up skipped: {exc}")


@pytest.fixture
def artifact_dir(tmp_path: Path) -> Path:
    path = Path(os.environ.get("PLAYGROUND_ARTIFACTS", tmp_path))
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_playground_in_a_real_browser(tmp_path: Path, artifact_dir: Path) -> None:
    support.require_chromium()

    pg = Playground(load_preset("paper-social"), port=0)
    try:
        with support.chromium(
            tmp_path / "profile", TIMEOUT, viewport={"width": 1400, "height": 900}
        ) as (ctx, page):
            page.goto(pg.url)
            page.wait_for_selector("canvas")
            page.get_by_role("button", name="Reset").wait_for()
            view = new_view(pg, set())
            session = view.session
            wait_until(lambda: session.status.t > 0.2, "the simulation to run")

            # alpha slider: arrow keys move it one step (0.01) from 1/3.
            support.press_keys(page, support.slider(page, "α (all UAVs)"), "ArrowRight", 10)
            wait_until(lambda: session.scenario.uavs[0].alpha > 0.4, "alpha to rise")
            assert all(u.alpha > 0.4 for u in session.scenario.uavs)

            # an edge checkbox of graph A (the Edges folder starts folded).
            page.get_by_text("Edges", exact=True).first.click()
            page.get_by_role("checkbox", name="A: 2–3").click()
            wait_until(
                lambda: (1, 2) not in {tuple(e) for e in session.scenario.position_edges},
                "edge 2-3 removed from graph A",
            )

            # preset dropdown.
            page.get_by_role("combobox", name="Preset").click()
            page.get_by_role("option", name="paper-nonsocial").click()
            wait_until(lambda: session.scenario.name == "paper-nonsocial", "the preset to load")
            assert session.scenario.uavs[0].alpha == 3.0
            wait_until(
                lambda: "Not certified" in view.panel.guarantee.guarantee_md.content, "panel"
            )

            # pause, reset (paused, so t stays at 0 however loaded the machine is), resume.
            wait_until(lambda: session.status.t > 1.0, "time to pass")
            page.get_by_role("button", name="Pause", exact=True).click()
            wait_until(lambda: not session.status.running, "Pause to stop the simulation")
            page.get_by_role("button", name="Reset", exact=True).click()
            wait_until(lambda: session.status.t == 0.0, "t back to 0 after Reset")
            page.get_by_role("button", name="Resume", exact=True).click()
            wait_until(lambda: session.status.t > 0.1, "Resume to run again")

            # a second tab gets its own simulation.
            second = ctx.new_page()
            second.goto(pg.url)
            second.get_by_role("button", name="Reset").wait_for()
            other = new_view(pg, {id_ for id_, v in pg.views.items() if v is view})
            assert other.session is not session
            assert other.session.scenario.name == "paper-social"
            assert session.scenario.name == "paper-nonsocial"
            second.close()
            wait_until(lambda: len(pg.views) == 1, "the closed tab's session to be freed")

            tidy_for_screenshot(page)
            time.sleep(2.0)  # let the trails and plots fill for the screenshot
            shot = artifact_dir / "playground.png"
            page.screenshot(path=str(shot))
            ctx.close()
    finally:
        pg.close()


def test_replay_html_opens_from_file(tmp_path: Path, artifact_dir: Path) -> None:
    support.require_chromium()
    from playwright.sync_api import sync_playwright

    from formation_playground import simulate
    from formation_playground.commands.cli import main

    npz, html = tmp_path / "run.npz", tmp_path / "replay.html"
    simulate(load_preset("paper-social"), duration=2.0).save(npz)
    assert main(["replay", str(npz), "--out", str(html)]) == 0
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True, args=ARGS
        )
        ctx.set_default_timeout(TIMEOUT * 1000)
        page = ctx.pages[0] if ctx.pages else ctx.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(html.as_uri())
        page.wait_for_selector("canvas")
        time.sleep(2.0)
        page.screenshot(path=str(artifact_dir / "replay.png"))
        ctx.close()
    assert not errors, errors
