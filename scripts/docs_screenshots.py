"""Regenerate the docs' screenshots of the playground (docs/*.png) from a real browser.

    .venv/bin/python scripts/docs_screenshots.py [--out docs] [--only NAME ...]

Tests never write into docs/ (tracked files); this explicit command does. For each picture it
starts the playground on a free port, opens Debian's chromium at 1600 × 1000 through
Playwright and saves (the names are the keys of :data:`SHOTS`):

- ``playground.png``: single-fleet mode (paper-social) at t = 8 s, the Gains and Graphs
  folders folded so that the Run folder and the Plots are in view;
- ``playground-compare.png``: compare mode (``serve --compare``) at the social UAV 1's
  largest departure (t ≈ 8.3 s), the Lesson panel open;
- ``playground-tradeoff.png``: compare mode with the trade-off curve and its dots in view;
- ``playground-communication.png``: range-wander at t = 4 s (UAV 5's link dropped) with the
  Communication folder open;
- ``playground-compare-links.png``: ``serve --compare-links`` (paper-social) at t = 9 s.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "devtools"))
from chromium import CHROMIUM, CHROMIUM_ARGS
from protocol_client import fly_to, wait_until

VIEWPORT = {"width": 1600, "height": 1000}


def wait_for(condition, what: str, timeout: float = 120.0) -> None:
    wait_until(condition, what, timeout)


def hide_toasts(page) -> None:
    """The "software WebGL" notification of a GPU-less machine has no place in the docs."""
    page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")


@contextlib.contextmanager
def playground_page(preset: str, compare: bool | str) -> Iterator[tuple[object, object]]:
    """A playground on ``preset`` and one chromium tab on it: (page, the tab's SessionView)."""
    from playwright.sync_api import sync_playwright

    from formation_playground import load_preset
    from formation_playground.app.server.playground import Playground

    pg = Playground(load_preset(preset), port=0, compare=compare)
    try:
        with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
            ctx = p.chromium.launch_persistent_context(
                profile,
                executable_path=CHROMIUM,
                headless=True,
                args=CHROMIUM_ARGS,
                viewport=VIEWPORT,
            )
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.set_default_timeout(120_000)  # software WebGL on a loaded machine is slow
            page.goto(pg.url)
            page.get_by_role("button", name="Pause").wait_for()
            wait_for(lambda: pg.views, "a session")
            view = next(iter(pg.views.values()))
            hide_toasts(page)
            yield page, view
            ctx.close()
    finally:
        pg.close()


def screenshot(page, path: Path) -> None:
    page.screenshot(path=str(path))


def restart_and_wait(view, t: float) -> None:
    """Start the run again now that the page is ready, and pause it once it reaches ``t``."""
    session = view.session
    session.reset()
    wait_for(lambda: session.status.t < 1.0, "the restart")
    wait_for(lambda: session.status.t >= t, f"t = {t} s")
    session.pause()


def lesson(out: Path) -> list[Path]:
    """playground-compare.png and playground-tradeoff.png (one session for both)."""
    with playground_page("paper-social", compare=True) as (page, view):
        restart_and_wait(view, 8.3)  # the social UAV 1's largest departure
        time.sleep(1.5)
        screenshot(page, out / "playground-compare.png")
        wait_for(lambda: view.tradeoff_worker.curve is not None, "the curve")
        wait_for(lambda: all(view.tradeoff_worker.dots), "the dots")
        time.sleep(1.0)
        page.get_by_text("Trade-off curve", exact=True).first.scroll_into_view_if_needed()
        time.sleep(1.0)
        screenshot(page, out / "playground-tradeoff.png")
    return [out / "playground-compare.png", out / "playground-tradeoff.png"]


def single(out: Path) -> list[Path]:
    with playground_page("paper-social", compare=False) as (page, view):
        for name in ("Gains", "Graphs"):  # folded, so that the Plots come into view
            page.get_by_text(name, exact=True).first.click()
        page.get_by_text("Plots", exact=True).first.scroll_into_view_if_needed()
        restart_and_wait(view, 8.0)  # the plots then hold the whole transient
        time.sleep(3.0)
        screenshot(page, out / "playground.png")
    return [out / "playground.png"]


def communication(out: Path) -> list[Path]:
    """range-wander at t = 4 s: UAV 5's link is down from 1.85 s to 9.6 s of flight."""
    with playground_page("range-wander", compare=False) as (page, view):
        session = view.session
        page.get_by_text("Communication", exact=True).first.click()
        fly_to(session, 4.0)
        live = view.panel.communication.live
        wait_for(lambda: "1 dropped" in live.content, "the dropped link in the live line")
        view.frame_fleet()  # UAV 5 and its dropped link in view too
        page.get_by_text("Now:", exact=False).first.scroll_into_view_if_needed()
        time.sleep(3.0)
        screenshot(page, out / "playground-communication.png")
    return [out / "playground-communication.png"]


def compare_links(out: Path) -> list[Path]:
    """``serve --compare-links``: ideal links above, positions only + observer below."""
    with playground_page("paper-social", compare="links") as (page, view):
        restart_and_wait(view, 9.0)
        time.sleep(3.0)  # a loaded machine's software WebGL can show a half-drawn frame first
        screenshot(page, out / "playground-compare-links.png")
    return [out / "playground-compare-links.png"]


#: Each shot: the pictures it writes, and how.
SHOTS: dict[str, tuple[tuple[str, ...], Callable[[Path], list[Path]]]] = {
    "lesson": (("playground-compare.png", "playground-tradeoff.png"), lesson),
    "single": (("playground.png",), single),
    "communication": (("playground-communication.png",), communication),
    "compare-links": (("playground-compare-links.png",), compare_links),
}


def pictures() -> list[str]:
    """Every picture this script makes."""
    return [name for names, _ in SHOTS.values() for name in names]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"))
    parser.add_argument("--only", nargs="+", choices=list(SHOTS), help="these shots only")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.only or list(SHOTS):
        for path in SHOTS[name][1](out):
            print(path, flush=True)


if __name__ == "__main__":
    main()
