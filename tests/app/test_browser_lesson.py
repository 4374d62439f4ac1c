"""The lesson end to end in a real browser (Debian's chromium via Playwright, 1600 × 1000).

Compare mode opens with the Lesson panel first; the 3D difference is measured on screen by
projecting every UAV and its ghost with the tab's own camera as viser reports it (pose, fov,
canvas size); the trade-off curve appears and its dot moves after an α change made with the
keyboard on the slider (which must not turn the camera); every *Show me* step runs.
Screenshots go to artifacts/browser-lesson/ (ignored by git). Figures are printed, not
asserted, except the issue's on-screen bounds.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

import support
from formation_playground import load_preset
from formation_playground.app.panels.lesson_steps import STEPS
from formation_playground.app.scene import camera
from formation_playground.app.server.playground import Playground
from formation_playground.app.tab.view import SessionView

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM, ARGS = support.CHROMIUM, support.CHROMIUM_ARGS
SHOTS = support.ARTIFACTS / "browser-lesson"
TIMEOUT = 120.0


# The top (px) of the first element whose whole text is each name, in one call: a locator
# call waits for the page's main thread, which software WebGL keeps busy (~2 s per call here).
TOPS = """names => Object.fromEntries(names.map(name => {
    const all = [...document.querySelectorAll("body *")];
    const own = all.filter(e => e.textContent.trim() === name
                           && ![...e.children].some(c => c.textContent.trim() === name));
    return [name, own.length ? own[0].getBoundingClientRect().y : null];
}))"""


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


def on_screen(view: SessionView, cam) -> list[dict[str, float]]:
    """Per fleet: UAV 1's distance to its ghost (px) and the smallest gap between two UAV
    bodies of the fleet (px, centre distance minus the drawn body width), projected with the
    client's camera."""
    st = cam._state
    R = camera.rotation(st.wxyz)
    shift = view.root.shift
    out = []
    for scene, snap in zip(view.scenes, view._last, strict=True):
        uav = snap.position + scene.offset + shift
        ghost = snap.reference_position + scene.offset + shift
        size = scene.options.body_size
        ends = np.concatenate([uav - 0.5 * size * R[:, 0], uav + 0.5 * size * R[:, 0]])
        # the far end of the line drawn from the ghost along the departure (scaled)
        mark = ghost + scene.options.departure_scale * (uav - ghost)
        pts = np.concatenate([uav, ghost, ends, mark])
        uv, depth = camera.project(pts, st.position, R, st.fov, st.image_width, st.image_height)
        n = snap.n
        centre, ref = uv[:n], uv[n : 2 * n]
        width = np.linalg.norm(uv[2 * n : 3 * n] - uv[3 * n : 4 * n], axis=1)
        gaps = [
            np.linalg.norm(centre[i] - centre[j]) - 0.5 * (width[i] + width[j])
            for i in range(n)
            for j in range(i + 1, n)
        ]
        mark_end = uv[4 * n : 5 * n]
        out.append(
            {"t": snap.t, "departure": float(np.linalg.norm(centre[0] - ref[0])),
             "mark": float(np.linalg.norm(mark_end[0] - ref[0])),
             "gap": float(min(gaps)), "in_front": bool(np.all(depth > 0))}
        )  # fmt: skip
    return out


def close_webgl_toast(page) -> None:
    """Cosmetic: close the "software WebGL" notification before screenshots."""
    try:
        toast = page.locator(".mantine-Notification-root button")
        if toast.count():
            toast.first.click(timeout=3000, no_wait_after=True)
    except Exception as exc:  # never fail the test on it
        print(f"toast not closed: {exc}")


def sample(pg: Playground, opened: float, out: list, ready: dict) -> None:
    """Append (wall s since opening, on_screen(...)) every 30 ms until the sim reaches 12 s
    (the social UAV 1 peaks at 8.3 s); note when the trade-off curve is first there."""
    end = time.monotonic() + TIMEOUT
    while time.monotonic() < end:
        views = list(pg.views.values())
        clients = list(pg.server.get_clients().values())
        if views and "curve" not in ready and views[0].tradeoff.curve is not None:
            ready["curve"] = time.monotonic() - opened
        if views and clients and views[0]._last and clients[0].camera._state.image_width:
            view, cam = views[0], clients[0].camera
            if view._last[0].t >= 12.0 and "curve" in ready:
                return
            if view._last[0].t < 12.0:
                out.append((time.monotonic() - opened, on_screen(view, cam)))
        time.sleep(0.03)


def test_the_lesson_in_a_real_browser() -> None:
    support.require_chromium()
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    pg = Playground(load_preset("paper-social"), port=0, compare=True)
    errors: list[str] = []
    try:
        with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
            ctx = p.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                viewport={"width": 1600, "height": 1000},
            )  # fmt: skip
            ctx.set_default_timeout(TIMEOUT * 1000)
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            opened = time.monotonic()
            page.goto(pg.url)
            # The on-screen departures are sampled from the moment the page opens (the run
            # starts with the tab), in a thread, while the panel is checked below.
            samples: list[tuple[float, list[dict[str, float]]]] = []
            ready: dict[str, float] = {}
            sampler = threading.Thread(
                target=sample, args=(pg, opened, samples, ready), daemon=True
            )
            sampler.start()

            # The playground's own panel at once, the Lesson first, then Run, Gains, Plots.
            page.get_by_text("Show me: Selfish or social?").wait_for()
            panel_seconds = time.monotonic() - opened
            tops = page.evaluate(TOPS, ["Lesson", "Run", "Gains", "Plots"])
            assert None not in tops.values(), f"a folder title is missing: {tops}"
            assert tops["Lesson"] < tops["Run"] < tops["Gains"] < tops["Plots"], tops
            assert not page.get_by_role("checkbox", name="A: 1–2").is_visible()  # collapsed
            view = wait_until(lambda: next(iter(pg.views.values()), None), "the tab's view")
            cam = next(iter(pg.server.get_clients().values())).camera
            close_webgl_toast(page)
            wait_until(lambda: view.session.status.t > 8.3, "the social peak (t = 8.3 s)")
            page.screenshot(path=str(SHOTS / "1-compare-peak.png"))
            sampler.join(timeout=TIMEOUT)

            # ---- the difference in 3D, measured on screen ------------------------------
            assert samples, "no on-screen sample"
            peak = [max(m[k]["departure"] for _, m in samples) for k in range(2)]
            smallest_gap = [min(m[k]["gap"] for _, m in samples) for k in range(2)]
            assert all(m[k]["in_front"] for _, m in samples for k in range(2))
            visible_at = {
                px: next((w for w, m in samples if m[1]["departure"] >= px), float("nan"))
                for px in (10, 25)
            }
            print(
                f"\nFIGURE panel shown {panel_seconds:.1f} s after opening the page; "
                f"UAV 1 on screen: non-social {peak[0]:.2f} px, social {peak[1]:.1f} px at peak; "
                f"social UAV 1 >= 10 px after {visible_at[10]:.1f} s, "
                f">= 25 px after {visible_at[25]:.1f} s (wall time from opening the page)"
            )
            assert peak[1] >= 25.0, f"social UAV 1 leaves its ghost by only {peak[1]:.1f} px"
            assert peak[0] <= 3.0, f"non-social UAV 1 moves {peak[0]:.1f} px"
            # the mark a student at the back sees: the line from the ghost, scaled, and
            # drawn GHOST_LINE_PX wide on screen
            mark = [max(m[k]["mark"] for _, m in samples) for k in range(2)]
            width = view.scenes[1].ghost_lines.thickness
            print(f"FIGURE departure mark of UAV 1: non-social {mark[0]:.2f} px, social "
                  f"{mark[1]:.1f} px long, {width:g} px wide")  # fmt: skip
            assert mark[1] >= 60.0, f"the social departure's mark is {mark[1]:.1f} px long"
            assert mark[0] < 5.0, f"the non-social departure's mark is {mark[0]:.1f} px long"
            for scene in view.scenes:
                assert scene.ghost_lines.thickness >= 4.0
                assert scene.ghost_lines.thickness_units == "screen"
                assert "lines to ghosts ×3" in scene.title_label.text
            assert min(smallest_gap) > 0.0, f"two UAV bodies overlap on screen: {smallest_gap}"

            # ---- the trade-off curve and its dot ---------------------------------------
            wait_until(lambda: view.tradeoff_worker.curve is not None, "the trade-off curve")
            curve = view.tradeoff_worker.curve
            print(
                f"FIGURE trade-off curve: {len(curve.points)} runs in {curve.seconds:.1f} s, "
                f"drawn in the page {ready.get('curve', float('nan')):.1f} s after opening it"
            )
            page.get_by_text("computed in", exact=False).first.wait_for()
            wait_until(lambda: all(view.tradeoff_worker.dots), "both dots")
            image = page.locator("img").last
            before_src = image.get_attribute("src")
            dot = view.tradeoff_worker.dots[1]
            page.get_by_role("combobox", name="Fleet").click()
            page.get_by_role("option", name=view.session.fleet_title(1), exact=True).click()
            wait_until(lambda: view.panel.fleet == 1, "the social fleet chosen in Gains")
            wxyz = np.array(cam._state.wxyz)
            # 1/3 to 0.43 in steps of 0.01
            support.press_keys(page, support.slider(page, "α (all UAVs)"), "ArrowRight", 10)
            wait_until(lambda: view.session.fleet_scenario(1).uavs[0].alpha > 0.4, "α up")
            time.sleep(1.0)  # a camera turn would have been reported by now
            assert np.allclose(cam._state.wxyz, wxyz, atol=1e-6), "arrow keys turned the camera"
            wait_until(
                lambda: view.tradeoff_worker.dots[1].alpha > dot.alpha, "the dot to follow α"
            )
            wait_until(lambda: image.get_attribute("src") != before_src, "the picture redrawn")
            page.get_by_text("Trade-off curve", exact=True).first.scroll_into_view_if_needed()
            page.screenshot(path=str(SHOTS / "2-tradeoff-dot-moved.png"))

            # ---- a UAV-count change rebuilds the edge checkboxes and charts (no errors) -----
            # One key press at a time, as a person who watches: a press applied at once rebuilds
            # the panel's per-UAV parts, and a second press sent meanwhile can miss the slider.
            for n in (4, 3):
                support.press_keys(page, support.slider(page, "UAV count"), "ArrowLeft", 1)
                wait_until(lambda n=n: view.session.fleet_scenario(1).n == n, f"{n} UAVs per fleet")
            wait_until(lambda: view.scenes[1].n == 3, "three UAVs drawn")
            time.sleep(1.5)  # let any late update reach the page

            # ---- every Show me step --------------------------------------------------------
            for index, step in enumerate(STEPS, start=1):
                name = f"Show me: {step.title.split('. ', 1)[1]}"
                page.get_by_role("button", name=name).click()  # scrolled into view first
                wait_until(lambda step=step: view.lesson.shown is step, f"{step.title} shown")
                wait_until(view.session.settled, "the step applied")
                if step.show_me.sigma == "linear":
                    wait_until(lambda: view.session.status.diverged, "the failure reported")
                    page.get_by_text("diverged", exact=False).first.wait_for()
                else:
                    wait_until(lambda: view.session.status.t > 1.5, f"{step.title} running")
                page.screenshot(path=str(SHOTS / f"step-{index}.png"))
            ctx.close()
    finally:
        pg.close()
    stale = [e for e in errors if "non-existent component" in e]
    assert not stale, stale
