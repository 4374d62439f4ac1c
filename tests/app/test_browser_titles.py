"""The fleets' names in a real browser (Debian's chromium via Playwright): after the lesson's
step 2 moves the red fleet to α = β = 1, the page's own text names it so, in the scene's title
above the fleet, in the Fleet dropdown and in the guarantee panel, and nowhere by its old
gains."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.app.tab.view import SessionView

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TIMEOUT = 120.0
NEW, OLD = "social: α = β = 1", "social: α = β = 1/3"

#: The texts of the page's innermost elements (each element whose text is not all in one
#: child), in one call: a locator call waits for the page's main thread, which software WebGL
#: keeps busy.
TEXTS = """() => [...document.querySelectorAll("body *")]
    .filter(e => ![...e.children].some(c => c.textContent.trim() === e.textContent.trim()))
    .map(e => e.textContent.trim()).filter(t => t)"""


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


def test_lesson_step_2_renames_the_red_fleet_in_the_page() -> None:
    support.require_chromium()
    pg = Playground(load_preset("paper-social"), port=0, compare=True)
    try:
        with (
            tempfile.TemporaryDirectory() as profile,
            support.chromium(Path(profile), TIMEOUT, viewport={"width": 1600, "height": 1000})
            as (_, page),
        ):  # fmt: skip
            page.goto(pg.url)
            page.get_by_text("Show me: The trade-off curve").click()
            view: SessionView = wait_until(  # type: ignore[assignment]
                lambda: next(iter(pg.views.values()), None), "the tab's view"
            )
            wait_until(lambda: view.session.gains(1) == (1.0, 1.0), "the red fleet at α = β = 1")
            # The scene's title: a label drawn over the canvas, its own element.
            page.wait_for_function(f"() => ({TEXTS})().includes({NEW!r})", timeout=TIMEOUT * 1e3)
            # The guarantee panel (collapsed until opened) names each fleet in its verdicts.
            page.get_by_text("Guarantee (Proposition 15)", exact=True).click()
            verdict = f"({TEXTS})().some(t => t.startsWith({NEW + ': '!r}))"
            page.wait_for_function(f"() => {verdict}", timeout=TIMEOUT * 1e3)
            # The Fleet dropdown offers the fleet under its new name.
            page.get_by_role("combobox", name="Fleet").click()
            page.get_by_role("option", name=NEW, exact=True).wait_for()
            texts = page.evaluate(TEXTS)
            assert not [t for t in texts if OLD in t], [t for t in texts if OLD in t]
            assert "non-social: α = β = 3" in texts  # the blue fleet kept its gains
    finally:
        pg.close()
