"""Real-browser test of the token: Debian's chromium opens the printed URL of
a playground bound to every interface; the page's cookie carries the token to the WebSocket
(viser's client builds the WebSocket URL without the query), so the tab gets its session; the
same page without the token is refused and gets none."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS
TIMEOUT = 90.0


@pytest.mark.browser
def test_the_token_url_works_in_a_real_browser_and_the_bare_url_does_not(tmp_path: Path) -> None:
    support.require_chromium()

    pg = Playground(load_preset("paper-social"), host="0.0.0.0", port=0)
    token = pg.guard.token
    assert token
    try:
        with support.chromium(tmp_path / "profile", TIMEOUT) as (ctx, page):
            bare = f"http://127.0.0.1:{pg.port}/"
            response = page.goto(bare)
            assert response is not None and response.status == 403
            assert "token" in page.content()
            time.sleep(1.0)
            assert pg.views == {}
            response = page.goto(f"{bare}?token={token}")
            assert response is not None and response.status == 200
            page.get_by_role("button", name="Reset").wait_for()
            view = support.wait_until(lambda: next(iter(pg.views.values()), None),
                                      "a session for the tab with the token", TIMEOUT)  # fmt: skip
            support.wait_until(lambda: view.session.status.t > 0.2, "the simulation", TIMEOUT)
            assert not any("foreign origin" in r for r in pg.guard.refused)
            ctx.close()
    finally:
        pg.close()
