"""A class of tabs on one server: the shared frame-rate governor, the per-tab read
check, one message per node per frame, the session cap, the status page, and (slow) ten live
tabs that must each keep a watchable frame rate. Figures for 20–100 tabs come from
benchmarks/classroom_load.py, not from here."""

from __future__ import annotations

import asyncio
import statistics
import threading
import time
import urllib.request
from collections.abc import Callable
from types import SimpleNamespace

import load_clients
import numpy as np
import pytest
import viser
from load_clients import TabCount, run_tabs
from protocol_client import ProtocolClient
from viser import _messages

import support
from formation_playground import load_preset
from formation_playground.app.server import frame_governor as fg
from formation_playground.app.server.playground import Playground
from formation_playground.app.server.workers import WorkerPool
from formation_playground.app.tab.reader import TabReader
from formation_playground.app.viser_adapter import FrameBatch
from formation_playground.warm_up import warm_up_stepping


def test_the_governor_lowers_every_tab_evenly_and_recovers() -> None:
    g = fg.FrameGovernor(loop=None)
    try:
        assert g.frame_hz == fg.MAX_HZ
        assert g.step(behind=1, loop_lag=0.0) == pytest.approx(fg.MAX_HZ * fg.DECREASE)
        assert g.step(behind=0, loop_lag=2 * fg.LOOP_LATE) == pytest.approx(
            fg.MAX_HZ * fg.DECREASE**2
        )
        assert g.step(behind=0, loop_lag=0.0, skipped=(1 + fg.SKIPPED) / 2) == pytest.approx(
            fg.MAX_HZ * fg.DECREASE**3
        )
        # turns late by a third of a frame (more than TURNS_LATE of it): lower; by a tenth: not
        hz = g.frame_hz
        assert g.step(0, 0.0, turns_late=g.pace.frame / 3) == pytest.approx(hz * fg.DECREASE)
        hz = g.frame_hz
        assert g.step(0, 0.0, turns_late=g.pace.frame / 10) == pytest.approx(hz + fg.INCREASE)
        for _ in range(100):
            g.step(behind=3, loop_lag=0.0)
        assert g.frame_hz == fg.MIN_HZ  # never a standstill
        g.step(behind=0, loop_lag=0.0)
        assert g.frame_hz == pytest.approx(fg.MIN_HZ + fg.INCREASE)
        for _ in range(100):
            g.step(behind=0, loop_lag=0.0)
        assert g.frame_hz == fg.MAX_HZ
    finally:
        g.close()


def test_at_the_lowest_frame_rate_a_session_still_keeps_real_time() -> None:
    """At the governor's lowest rate a turn owes a third of a second of sim time, more than
    MAX_BACKLOG: capped at that alone, the simulation ran at 0.78x real time, and the governor,
    told it was behind, kept the rate at its lowest (seen on a first start beside a
    software-WebGL tab)."""
    from formation_playground.app.session.session import Session

    session = Session(
        load_preset("paper-social"), frame_hz=fg.MIN_HZ, plot_hz=1.0, status_hz=1.0
    ).start()
    try:

        def turn() -> tuple[float, float]:
            """(sim time, wall time) just after the next turn stepped (the clock moves then)."""
            before = session.sim_time
            support.wait_until(lambda: session.sim_time != before, "a turn", 10)
            return session.sim_time, time.monotonic()

        turn()
        session.take_backlog_peak()
        (t0, w0), _ = turn(), time.sleep(2.0)
        t1, w1 = turn()
        assert (t1 - t0) / (w1 - w0) == pytest.approx(1.0, abs=0.05)
        assert session.take_backlog_peak() <= fg.BEHIND  # the governor hears of no lag
    finally:
        session.close()


def test_plots_and_status_run_at_fractions_of_the_frame_rate() -> None:
    full = fg.pace_at(30.0)
    assert full.frame == pytest.approx(1 / 30) and full.plot == pytest.approx(1 / 5)
    assert full.status == pytest.approx(1 / 3.75)
    slow = fg.pace_at(6.0)
    assert slow.plot == pytest.approx(1 / 1) and slow.status == pytest.approx(1 / 0.75)


def test_a_tab_is_drawn_again_only_once_it_has_read_the_last_frame() -> None:
    buffer = SimpleNamespace(message_counter=0, generator_cursors={})
    reader = TabReader(buffer)
    assert reader.caught_up()  # nothing sent yet
    buffer.message_counter = 12  # a frame: messages 0..11
    reader.mark()
    buffer.generator_cursors[7] = 5  # the tab's producer took messages up to 5
    assert not reader.caught_up() and reader.skipped == 1
    buffer.generator_cursors[7] = 11
    assert reader.caught_up()
    assert TabReader(None).caught_up()  # the shared scene: viser drops stale frames itself


def test_one_message_per_node_carries_every_property_of_the_frame() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        lines = server.scene.add_line_segments("/lines", np.zeros((2, 2, 3)), (0, 0, 0))
        frame = server.scene.add_frame("/f", show_axes=False)
        buffer = server._websock_server.get_message_buffer()
        before = buffer.message_counter
        batch = FrameBatch()
        points = np.arange(12.0).reshape(2, 2, 3)
        colors = np.full((2, 2, 3), 7, dtype=np.uint8)
        batch.props(lines, points=points)
        batch.props(lines, colors=colors)
        batch.pose(frame, position=np.array([1.0, 2.0, 3.0]))
        batch.pose(frame, position=np.array([1.0, 2.0, 3.0]))  # unchanged: nothing more
        assert batch.send() == 2
        new = [buffer.message_from_id[k] for k in range(before, buffer.message_counter)
               if k in buffer.message_from_id]  # fmt: skip
        updates = [m for m in new if isinstance(m, _messages.SceneNodeUpdateMessage)]
        assert len(updates) == 1 and set(updates[0].updates) == {"points", "colors"}
        assert np.array_equal(updates[0].updates["points"], points.astype(np.float32))
        points[0, 0, 0] = 99.0  # the caller's array may change: the queued copy does not
        assert updates[0].updates["points"][0, 0, 0] == 0.0
        assert np.array_equal(lines.points, np.arange(12.0).reshape(2, 2, 3))
        assert np.array_equal(lines.colors, colors)
        assert np.allclose(frame.position, [1.0, 2.0, 3.0])
        moves = [m for m in new if isinstance(m, _messages.SetPositionMessage)]
        assert [m.position for m in moves] == [(1.0, 2.0, 3.0)]
        batch.props(lines, points=lines.points.copy())  # the same values: nothing to send
        assert batch.send() == 0
        # a tolerance: moves within it since the last sent position are not sent; they add up
        batch.pose(frame, position=np.array([1.004, 2.0, 3.0]), tolerance=0.005)
        batch.pose(frame, position=np.array([1.0, 1.996, 3.0]), tolerance=0.005)
        assert batch.send() == 0 and np.allclose(frame.position, [1.0, 2.0, 3.0])
        batch.pose(frame, position=np.array([1.0, 2.0, 3.006]), tolerance=0.005)
        assert batch.send() == 1 and np.allclose(frame.position, [1.0, 2.0, 3.006])
    finally:
        server.stop()


def _tabs(
    url: str, tabs: int, seconds: float, settle: float,
    enough: Callable[[list[TabCount]], bool] | None = None,
) -> list[TabCount]:  # fmt: skip
    # The sessions' first step would compile the stepping path (half a minute from an empty
    # cache, as in CI's first test module): compile or load it now, so that the measured
    # window sees the simulations as a user of a warmed-up server does.
    warm_up_stepping()
    return asyncio.run(run_tabs(url, tabs, seconds, settle, None, 0.05, enough))


def _each_told_and_the_loaded_ones_moving(counts: list[TabCount]) -> bool:
    return all(c.first_text for c in counts) and all(
        c.scene_updates > 0 for c in counts if "loading" in c.first_text
    )


def test_past_the_cap_a_new_tab_is_told_the_server_is_busy() -> None:
    pg = Playground(load_preset("paper-social"), port=0, max_sessions=2)
    try:
        # Each tab's session is built in turn: under CI's load the third tab's note came after
        # 2.5 s once, so the tabs have 5 s to be told and to move; they stop once they are.
        counts = _tabs(pg.url, 3, seconds=5.0, settle=0.0,
                       enough=_each_told_and_the_loaded_ones_moving)  # fmt: skip
        texts = sorted(c.first_text for c in counts)
        assert texts[-1].startswith("**server busy: 2 sessions** (at most 2 at once"), texts
        assert all("loading the simulation" in t for t in texts[:2]), texts
        assert pg.refused_busy == 1
        assert all(c.scene_updates > 0 for c in counts if "loading" in c.first_text)
        status = pg.status_text()  # the tabs have closed by now: their sessions are gone
        assert "(one simulation per tab; cap 2, 1 tabs told busy)" in status, status
    finally:
        pg.close()


def test_in_shared_mode_a_tab_past_the_cap_gets_no_page_and_no_websocket() -> None:
    """--shared: every connected tab receives the shared scene and panel (and could press its
    buttons), so a note inside the page would not keep a busy tab out: the page and the
    WebSocket upgrade are refused with HTTP 503 instead."""
    from websockets.exceptions import InvalidStatus

    pg = Playground(load_preset("paper-social"), port=0, shared=True, max_sessions=1)
    watching = None
    try:
        assert _read(pg.url).lower().lstrip().startswith("<!doctype html")  # room: the page
        watching = ProtocolClient(pg.url)
        support.wait_until(lambda: pg.session_count == 1, "one watching tab", 60)
        with pytest.raises(urllib.error.HTTPError) as page:
            urllib.request.urlopen(pg.url, timeout=10)
        with page.value as refused:
            assert refused.code == 503 and refused.headers["Retry-After"] == "30"
            assert "server busy: 1 sessions (at most 1 at once" in refused.read().decode()
        with pytest.raises(InvalidStatus) as upgrade:
            ProtocolClient(pg.url)
        assert upgrade.value.response.status_code == 503
        assert pg.session_count == 1 and pg.refused_busy == 2
        watching.close()
        watching = None
        support.wait_until(lambda: pg.session_count == 0, "the tab gone", 30)
        assert _read(pg.url).lower().lstrip().startswith("<!doctype html")  # room again
    finally:
        if watching is not None:
            watching.close()
        pg.close()


def _read(url: str) -> str:
    with urllib.request.urlopen(url, timeout=10) as response:
        return response.read().decode()


def test_the_status_page_lists_the_sessions_behind_the_token(capsys) -> None:
    pg = Playground(load_preset("paper-social"), port=0, require_token=True, log_period=0.5)
    client = None
    try:
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{pg.port}/_status", timeout=10)
        refused.value.close()  # an open response would hold the server's stop for 6 s
        assert refused.value.code == 403
        page = f"http://127.0.0.1:{pg.port}/_status?token={pg.guard.token}"
        text = _read(page)
        assert text.startswith("formation-playground: 0 sessions (one simulation per tab; cap")
        client = ProtocolClient(pg.url)
        support.wait_until(lambda: pg.views, "a session", 60)
        (view,) = pg.views.values()
        support.wait_until(lambda: view.session.status.real_time_factor, "a measured rate", 60)
        text = _read(page)
        first, tab = text.splitlines()[:2]
        assert first.startswith("formation-playground: 1 sessions"), text
        assert "1 running simulations at" in first and "event loop lag" in first
        assert tab.startswith(f"  {view.session.name}: t = ") and "× real time" in tab
        assert "turns late by" in first
        # the session's turns run on the playground's one scheduler thread, not a thread of its own
        assert len(pg.scheduler) == 1 and pg.scheduler.thread.is_alive()
        assert not [t for t in threading.enumerate() if t.name == f"{view.session.name}-sim"]
        support.wait_until(lambda: "1 sessions" in capsys.readouterr().out, "a log line", 10)
    finally:
        if client is not None:
            client.close()
        pg.close()


@pytest.mark.slow
@pytest.mark.alone
@pytest.mark.parametrize("workers", [1, 2])
def test_ten_tabs_each_keep_a_watchable_frame_rate_and_real_time(workers: int) -> None:
    """Ten tabs in another process (so their CPU is not the server's) for 4 s after 4 s: on
    one server process, and spread over two worker processes behind the front (serve
    --workers 2), where the clocks come from the status page."""
    tabs, seconds, settle = 10, 4.0, 4.0
    if workers == 1:
        pg = Playground(load_preset("paper-social"), port=0)
        url, stop = pg.url, pg.close

        def clocks() -> dict[str, float]:
            return {v.session.name: v.session.sim_time for v in list(pg.views.values())}

        support.wait_until(lambda: pg.tradeoff.curve_known(pg.scenario), "the trade-off curve", 120)
    else:
        pool = WorkerPool(
            load_preset("paper-social"), workers, host="127.0.0.1", port=0, token=None,
            dt=0.02, compare=False, max_sessions=50, say=lambda line: None,
        )  # fmt: skip
        pool.start()
        url, stop = f"http://127.0.0.1:{pool.front.port}", pool.close

        def clocks() -> dict[str, float]:
            return load_clients.simulation_clocks(url)

        # (each worker's trade-off curve, about a second of runs, ends within the settle)
    try:
        clients = load_clients.spawn(url, tabs, seconds, settle)
        time.sleep(settle)
        start = clocks()
        assert len(start) == tabs
        wall0 = time.monotonic()
        time.sleep(seconds)
        end = clocks()
        wall = time.monotonic() - wall0
        rtf = [(end[k] - start[k]) / wall for k in start]
        counts = load_clients.counts_of(clients, timeout=60)
    finally:
        stop()
    rates = [c["scene_updates_per_s"] for c in counts]
    print(f"\n10 tabs, {workers} process(es): scene updates/s min {min(rates):.1f} / median "
          f"{statistics.median(rates):.1f}; real-time factor min {min(rtf):.3f}")  # fmt: skip
    assert min(rates) >= 20.0, rates
    assert min(rtf) >= 0.95, rtf


def test_the_cap_is_a_serve_flag_with_a_checked_range() -> None:
    import argparse

    from formation_playground.app.commands import serve

    parser = argparse.ArgumentParser()
    serve.add_arguments(parser)
    assert parser.parse_args(["--max-sessions", "7"]).max_sessions == 7
    assert parser.parse_args([]).max_sessions is None  # the server's default
    with pytest.raises(SystemExit):
        parser.parse_args(["--max-sessions", "0"])
    with pytest.raises(ValueError, match="max_sessions = 0: must be at least 1"):
        Playground(load_preset("paper-social"), port=0, max_sessions=0)


def test_plots_go_out_with_the_frames_when_the_tab_reads_between_ticks() -> None:
    """A tab that reads each frame before the next tick (the read check says "unread" just
    after a frame is queued) still gets its plots: both are asked for once per tick."""
    from formation_playground.app.session.session import Hooks, Session

    counts = {"frames": 0, "plots": 0, "unread": False}

    def on_frame(snaps: object) -> None:
        counts["frames"] += 1
        counts["unread"] = True

    def wanted() -> bool:
        ok = not counts["unread"]
        counts["unread"] = False  # read by the next question
        return ok

    def on_plot(histories: object) -> None:
        counts["plots"] += 1

    hooks = Hooks(on_frame=on_frame, on_plot=on_plot, frame_wanted=wanted)
    session = Session(load_preset("paper-social"), hooks=hooks).start()
    try:
        support.wait_until(lambda: counts["plots"] >= 5, "five plot updates", 30)
        assert counts["frames"] >= 5
    finally:
        session.close()


def test_a_slow_tab_caught_up_only_now_and_then_still_gets_every_plot_it_can() -> None:
    """A tab whose reader catches up twice a second (a slow, software-rendered page) gets a
    plot each time it does, not only when a plot happens to fall due at that very turn: the
    plots never freeze while its frames go on."""
    from formation_playground.app.session.session import Hooks, Session

    READS_EVERY = 0.5  # s
    caught_up_at: list[float] = []
    plots: list[float] = []

    def wanted() -> bool:
        now = time.monotonic()
        if not caught_up_at or now - caught_up_at[-1] >= READS_EVERY:
            caught_up_at.append(now)
            return True
        return False

    hooks = Hooks(on_plot=lambda histories: plots.append(time.monotonic()), frame_wanted=wanted)
    session = Session(load_preset("paper-social"), hooks=hooks).start()
    try:
        support.wait_until(lambda: len(caught_up_at) >= 13, "twelve catch-ups after the first", 60)
    finally:
        session.close()
    # every catch-up after the first brings the plot that fell due meanwhile (a plot is due
    # every 0.1 s, a catch-up comes every 0.5 s)
    answered = sum(any(abs(p - c) < 0.05 for p in plots) for c in caught_up_at[1:13])
    assert answered == 12, f"plots at {answered} of 12 catch-ups"
