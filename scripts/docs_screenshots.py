"""Regenerate the README's screenshots of the playground (docs/*.png) from a real browser.

    .venv/bin/python scripts/docs_screenshots.py [--out docs]

Tests never write into docs/ (tracked files); this explicit command does. It starts the
playground on a free port, opens Debian's chromium at 1600 × 1000 through Playwright and
saves:

- ``playground.png``: single-fleet mode (paper-social) after a few seconds, Plots in view;
- ``playground-compare.png``: compare mode (``serve --compare``) at the social UAV 1's
  largest departure (t ≈ 8.3 s), the Lesson panel open;
- ``playground-tradeoff.png``: compare mode with the trade-off curve and its dots in view.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "devtools"))
from chromium import CHROMIUM, CHROMIUM_ARGS

from formation_playground import load_preset
from formation_playground.app.server.playground import Playground

VIEWPORT = {"width": 1600, "height": 1000}


def wait_for(condition, what: str, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.05)
    raise TimeoutError(f"timed out waiting for {what}")


def hide_toasts(page) -> None:
    """The "software WebGL" notification of a GPU-less machine has no place in the docs."""
    page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")


def shoot(out: Path, compare: bool) -> None:
    from playwright.sync_api import sync_playwright

    pg = Playground(load_preset("paper-social"), port=0, compare=compare)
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
            page.goto(pg.url)
            page.get_by_role("button", name="Pause").wait_for()
            wait_for(lambda: pg.views, "a session")
            view = next(iter(pg.views.values()))
            hide_toasts(page)
            if compare:
                view.session.reset()  # start the run now that the page is ready
                wait_for(lambda: view.session.status.t < 1.0, "the restart")
                wait_for(lambda: view.session.status.t >= 8.3, "the social peak")
                view.session.pause()
                time.sleep(1.5)
                page.screenshot(path=str(out / "playground-compare.png"))
                wait_for(lambda: view.tradeoff_worker.curve is not None, "the curve")
                wait_for(lambda: all(view.tradeoff_worker.dots), "the dots")
                time.sleep(1.0)
                page.get_by_text("Trade-off curve", exact=True).first.scroll_into_view_if_needed()
                time.sleep(1.0)
                page.screenshot(path=str(out / "playground-tradeoff.png"))
            else:
                for name in ("Gains", "Graphs"):
                    page.get_by_text(name, exact=True).first.click()
                page.get_by_text("Plots", exact=True).first.scroll_into_view_if_needed()
                wait_for(lambda: view.session.status.t >= 8.0, "some flight")
                page.screenshot(path=str(out / "playground.png"))
            ctx.close()
    finally:
        pg.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"))
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shoot(out, compare=True)
    shoot(out, compare=False)
    for name in ("playground-compare.png", "playground-tradeoff.png", "playground.png"):
        print(out / name)


if __name__ == "__main__":
    main()
