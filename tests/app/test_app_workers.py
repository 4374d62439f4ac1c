"""``serve --workers``: playground servers behind one front (app/front.py, app/workers.py).

In process: two Playgrounds behind a Front, with real WebSocket clients of viser's protocol and
real HTTP requests through it: tabs spread evenly and each one live, the workers' token and
Origin checks at the front's address, the joined status page, a worker taken out, a slow
reader still dropped through the front. Then (slow) ``serve --workers 2`` as a user runs it.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator

import msgspec.msgpack
import pytest
import viser
from load_clients import CAMERA
from protocol_client import ProtocolClient, page_origin
from websockets.sync.client import connect

import support
from formation_playground import Scenario, load_preset
from formation_playground.app.server.front import parse_head, with_connection_close
from formation_playground.app.server.playground import workers_hint
from formation_playground.app.server.workers import COMPILING
from support import http_status, ws_status

Pair = support.BehindAFront  # a front and two workers, in this process

SUBPROTOCOL = f"viser-v{viser.__version__}"
UPGRADE = (
    b"GET /?token=abc HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nupgrade: WebSocket\r\n"
    b"Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\n\r\n"
)


# ---- the request head -------------------------------------------------------------------------
def test_the_front_reads_the_path_and_a_websocket_upgrade_from_the_head() -> None:
    head = parse_head(UPGRADE)
    assert head is not None and head.upgrade and head.path == "/" and head.raw == UPGRADE
    page = parse_head(b"GET /_status.json?token=x HTTP/1.1\r\nHost: h\r\n\r\n")
    assert page is not None and not page.upgrade and page.path == "/_status.json"
    # "Connection: Upgrade" alone is not a WebSocket upgrade
    plain = parse_head(b"GET / HTTP/1.1\r\nConnection: Upgrade\r\nUpgrade: h2c\r\n\r\n")
    assert plain is not None and not plain.upgrade
    for junk in (b"\x16\x03\x01 hello\r\n\r\n", b"GET /\r\n\r\n", b"GET / SPDY/3\r\n\r\n"):
        assert parse_head(junk) is None


def test_the_status_request_asks_the_workers_to_close_after_their_answer() -> None:
    closed = with_connection_close(UPGRADE)
    lines = closed.split(b"\r\n")
    assert lines.count(b"Connection: close") == 1 and b"Connection: Upgrade" not in lines
    assert closed.endswith(b"\r\n\r\n") and b"Host: 127.0.0.1:8080" in lines
    added = with_connection_close(b"GET /_status HTTP/1.1\r\nHost: h\r\n\r\n")
    assert added == b"GET /_status HTTP/1.1\r\nHost: h\r\nConnection: close\r\n\r\n"


def test_one_full_process_on_a_machine_with_cores_to_spare_suggests_workers() -> None:
    line = workers_hint(sessions=40, frame_hz=13.6, cores=2)
    assert line is not None and "40 tabs share one process" in line and "14 frames/s" in line
    assert "serve --workers 2" in line
    assert "serve --workers 4" in (workers_hint(40, 13.6, cores=16) or "")  # at most 4
    assert workers_hint(40, 13.6, cores=1) is None  # nothing to spread over
    assert workers_hint(5, 13.6, cores=2) is None  # a few tabs on a slow machine
    assert workers_hint(40, 25.0, cores=2) is None  # the process keeps up


# ---- two workers behind a front, in this process -----------------------------------------------
@pytest.fixture
def pair() -> Iterator[Pair]:
    p = support.BehindAFront()
    yield p
    p.close()


@pytest.fixture
def guarded() -> Iterator[Pair]:
    p = support.BehindAFront(token="s3cret-token")
    yield p
    p.close()


def _get(url: str) -> tuple[int, str, dict]:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status, response.read().decode(), dict(response.headers)
    except urllib.error.HTTPError as exc:
        with exc:
            return exc.code, exc.read().decode(), dict(exc.headers)


def test_tabs_through_the_front_are_spread_evenly_and_each_one_moves(pair: Pair) -> None:
    status, page, _ = _get(pair.url)
    assert status == 200 and "<html" in page.lower()  # viser's page, through the front
    clients = [ProtocolClient(pair.url) for _ in range(4)]
    try:
        support.wait_until(lambda: all(len(pg.views) == 2 for pg in pair.workers),
                           "two sessions on each worker", 60)  # fmt: skip
        assert pair.front.tabs() == {"worker1": 2, "worker2": 2}
        sessions = [v.session for pg in pair.workers for v in pg.views.values()]
        support.wait_until(lambda: all(s.sim_time > 0.5 for s in sessions), "every simulation", 60)
        before = [c.frames for c in clients]
        time.sleep(1.0)
        assert all(c.frames > b + 5 for c, b in zip(clients, before, strict=True))
    finally:
        for c in clients:
            c.close()
    support.wait_until(lambda: pair.front.tabs() == {"worker1": 0, "worker2": 0}, "tabs gone", 30)
    support.wait_until(lambda: not any(pg.views for pg in pair.workers), "sessions freed", 30)
    # a fifth tab after the four left: the workers are even again, so either one takes it
    with ProtocolClient(pair.url):
        support.wait_until(lambda: sum(len(pg.views) for pg in pair.workers) == 1, "one", 60)


def test_behind_the_front_the_workers_check_the_token_and_origin_at_its_address(
    guarded: Pair,
) -> None:
    front = f"http://127.0.0.1:{guarded.front.port}"
    status, text, _ = _get(front + "/")
    assert status == 403 and "needs its token" in text
    status, _, headers = _get(guarded.url)
    assert status == 200
    # the cookie is named for the front's port: every worker accepts it
    assert f"formation_playground_token_{guarded.front.port}=s3cret-token" in headers["Set-Cookie"]
    assert ws_status(guarded.url, origin=front) == 101
    assert ws_status(guarded.url, origin="http://evil.example") == 403
    assert ws_status(front, origin=front) == 403  # no token
    # a worker's own port is not the page's origin: tabs come through the front
    own = f"http://127.0.0.1:{guarded.workers[0].server.get_port()}"
    assert ws_status(guarded.url, origin=own) == 403
    refused = [r for pg in guarded.workers for r in pg.guard.refused]
    assert any("foreign origin 'http://evil.example'" in r for r in refused)


def test_behind_the_front_a_foreign_host_is_refused(pair: Pair) -> None:
    """DNS rebinding through the front: the workers answer the front's own names only."""
    port = pair.front.port
    assert http_status(port, f"127.0.0.1:{port}") == 200
    assert http_status(port, f"localhost:{port}", "/_status.json") == 200
    for foreign in (f"evil.example:{port}", f"127.0.0.1.nip.io:{port}", None):
        assert http_status(port, foreign) == 403, foreign
        assert http_status(port, foreign, "/_status.json") == 403, foreign
    front = f"http://127.0.0.1:{port}"
    assert ws_status(front, front, Host=f"evil.example:{port}") == 403


def test_the_status_page_joins_every_worker_behind_the_token(guarded: Pair) -> None:
    front = f"http://127.0.0.1:{guarded.front.port}"
    assert _get(front + "/_status")[0] == 403
    assert _get(front + "/_status.json")[0] == 403
    clients = [ProtocolClient(guarded.url) for _ in range(2)]
    try:
        support.wait_until(lambda: all(len(pg.views) == 1 for pg in guarded.workers),
                           "a session on each worker", 60)  # fmt: skip
        status, text, _ = _get(front + "/_status?token=s3cret-token")
        assert status == 200
        lines = text.splitlines()
        assert lines[0] == "formation-playground: 2 tabs over 2 worker processes", text
        for name in ("worker1", "worker2"):
            assert any(line.startswith(f"[{name}] formation-playground: 1 sessions")
                       for line in lines), text  # fmt: skip
            assert any(line.startswith(f"[{name}]   tab") for line in lines), text
        status, body, headers = _get(front + "/_status.json?token=s3cret-token")
        assert status == 200 and headers["Content-Type"].startswith("application/json")
        workers = json.loads(body)["workers"]
        assert [w["worker"] for w in workers] == ["worker1", "worker2"]
        for w, pg in zip(workers, guarded.workers, strict=True):
            assert w["tabs"] == 1 and w["sessions"] == 1 and w["max_sessions"] == pg.max_sessions
            (sim,) = w["simulations"]
            assert sim["name"] == next(iter(pg.views.values())).session.name
            assert sim["t"] >= 0.0
    finally:
        for c in clients:
            c.close()


def test_a_worker_taken_out_gets_no_new_tabs_and_none_left_is_said(pair: Pair) -> None:
    pair.front.remove("worker1")
    clients = [ProtocolClient(pair.url) for _ in range(2)]
    try:
        support.wait_until(lambda: len(pair.workers[1].views) == 2, "both on worker2", 60)
        assert not pair.workers[0].views
    finally:
        for c in clients:
            c.close()
    pair.front.remove("worker2")
    status, text, _ = _get(pair.url)
    assert status == 503 and "no worker" in text


def test_a_worker_that_does_not_answer_is_a_bad_gateway(pair: Pair) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    pair.front.remove("worker1")
    pair.front.remove("worker2")
    pair.front.add("gone", port)
    status, text, _ = _get(pair.url)
    assert status == 502 and "gone is not answering" in text


@pytest.mark.slow  # 1000 UAVs to fill the buffers fast: 3 s (the same drop without a front is
# in the fast tier, tests/app/test_security.py)
def test_a_tab_that_stops_reading_is_dropped_through_the_front_and_its_session_freed() -> None:
    """The front copies with backpressure and a timeout of its own: a tab that reads nothing
    fills the buffers on its way, then the worker's guard (security.py) or the front drops
    it, whichever waits first, and its session is freed; nothing grows without bound."""
    data = load_preset("paper-social").model_dump(mode="json")
    data["uavs"] = [{**data["uavs"][0], "initial": None, "shape": [0.0, 1.5 * i, 0.0]}
                    for i in range(1000)]  # fmt: skip
    data["position_edges"] = [[i, i + 1] for i in range(999)]
    p = support.BehindAFront(scenario=Scenario.model_validate(data))
    try:
        p.front.send_timeout = 1.0
        for pg in p.workers:
            pg.guard.send_timeout = 0.5
        ws = connect(p.url.replace("http://", "ws://"), subprotocols=[SUBPROTOCOL],
                     open_timeout=10, max_size=None, origin=page_origin(p.url))  # fmt: skip
        ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        ws.send(msgspec.msgpack.encode(CAMERA))  # viser counts a tab once it sends its camera
        support.wait_until(lambda: any(pg.views for pg in p.workers), "a session", 60)
        # the client's reader thread is not started: it reads nothing from now on
        support.wait_until(
            lambda: p.front.dropped + sum(pg.guard.dropped for pg in p.workers) >= 1,
            "the slow reader dropped", 120,
        )  # fmt: skip
        support.wait_until(lambda: not any(pg.views for pg in p.workers), "its session freed", 30)
        support.wait_until(lambda: sum(p.front.tabs().values()) == 0, "the front let go", 30)
        ws.socket.close()
    finally:
        p.close()


# ---- serve --workers 2, as a user runs it -------------------------------------------------------
def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _serve_workers(env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "formation_playground", "serve", "--workers", "2",
         "--port", "0", "--single", "--host", "0.0.0.0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **env},
        # Ctrl-C as from a terminal: a suite started in the background (`.ci/run &`) passes on
        # an ignored SIGINT, and Python then keeps ignoring it (as test_limits.py does)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip


@pytest.mark.slow
def test_serve_with_workers_on_an_empty_cache_says_the_first_worker_compiles(tmp_path) -> None:
    """Where numba's cache lacks the maths, the first worker says it compiles them (and the
    parent promises no wait of its own); Ctrl-C then stops it mid-compile."""
    proc = _serve_workers({"NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    try:
        support.wait_until(lambda: COMPILING in "".join(lines), "the compiling line", 120)
        text = "".join(lines)
        assert f"[worker1] {COMPILING}" in text and text.count(COMPILING) == 1
        assert "starting 2 worker processes\n" in text
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(timeout=10)


@pytest.mark.slow
def test_serve_with_workers_spreads_the_tabs_restarts_a_dead_worker_and_stops_on_ctrl_c() -> None:
    from formation_playground.warm_up import warm_up

    warm_up()  # the maths in numba's cache (compiled here if not yet): a warm start
    proc = _serve_workers({})
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    try:
        text = support.wait_until(
            lambda: "sessions: " in "".join(lines) and "".join(lines), "the start lines", 300
        )
        assert "starting 2 worker processes\n" in text
        # a warm start: nothing to compile, so no wait is announced
        assert COMPILING not in text and "compiles" not in text and "minute" not in text
        assert "one simulation per tab, spread over 2 worker processes" in text
        assert "secret token" in text  # off loopback: the token, as without workers
        url = next(w for w in text.split() if w.startswith("http://localhost:"))
        assert "/?token=" in url and text.count("http://") == 1
        bare = url.split("/?")[0]
        assert _get(bare + "/")[0] == 403  # every worker has the one token
        workers = _children(proc.pid)
        assert len(workers) == 2
        clients = [ProtocolClient(url) for _ in range(2)]
        support.wait_until(lambda: all(c.frames > 30 for c in clients), "frames on both", 60)
        status = json.loads(_get(url.replace("/?", "/_status.json?"))[1])
        assert sorted(w["sessions"] for w in status["workers"]) == [1, 1]
        for c in clients:
            c.close()
        # one worker dies: the other goes on, the parent says so and starts it again
        os.kill(workers[0], signal.SIGKILL)
        support.wait_until(lambda: "warning: worker1 stopped" in "".join(lines), "the warning", 30)
        with ProtocolClient(url) as c:
            try:
                support.wait_until(lambda: c.frames > 30, "frames from the other worker", 60)
            except AssertionError as exc:  # (seen once in CI, not reproduced: say what was)
                said = "".join(lines)[-3000:]
                raise AssertionError(f"{exc}; the tab got {c.frames} frames, closed: {c.closed}; "
                                     f"serve said:\n{said}") from None  # fmt: skip
        support.wait_until(lambda: "worker1 serves again" in "".join(lines), "worker1 again", 120)
        again = [pid for pid in _children(proc.pid) if pid != workers[1]]
        assert len(again) == 1 and again[0] != workers[0]
        clients = [ProtocolClient(url) for _ in range(2)]  # one on each again
        status_url = url.replace("/?", "/_status.json?")
        support.wait_until(
            lambda: sorted(w["sessions"] for w in json.loads(_get(status_url)[1])["workers"])
            == [1, 1], "a tab on each worker", 60,
        )  # fmt: skip
        for c in clients:
            c.close()
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        assert proc.wait(timeout=30) == 130
        for pid in (workers[1], again[0]):
            support.wait_until(lambda pid=pid: not support.alive(pid), "every worker stopped", 30)
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(timeout=10)
