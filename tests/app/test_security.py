"""serve's guard, tested with real WebSocket
clients that set the Origin header as a browser does.

- a foreign Origin gets HTTP 403 on the upgrade; the page's own origins are accepted;
- off loopback a random token is required, on the page and on the WebSocket (URL or cookie);
- an incoming message above the cap closes that connection (1009);
- a client that stops reading is dropped, and its session is freed;
- an address that cannot be bound fails at once.
"""

from __future__ import annotations

import time
import urllib.error
import urllib.request
from collections.abc import Iterator

import hostile_clients
import pytest
import viser
from protocol_client import ProtocolClient
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

import support
from formation_playground import Scenario, load_preset
from formation_playground.app.server import security
from formation_playground.app.server.playground import Playground
from formation_playground.app.server.security import MAX_MESSAGE_BYTES, WebSocketGuard
from support import http_status, ws_status

SUBPROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture
def local() -> Iterator[Playground]:
    pg = Playground(load_preset("paper-social"), port=0)
    yield pg
    pg.close()


@pytest.fixture
def exposed() -> Iterator[Playground]:
    """Bound to every interface, as ``serve --host 0.0.0.0``: a token is required."""
    pg = Playground(load_preset("paper-social"), host="0.0.0.0", port=0)
    yield pg
    pg.close()


def test_foreign_origins_are_refused_with_403(local: Playground) -> None:
    port = local.port
    assert ws_status(local.url, "http://evil.example") == 403
    assert ws_status(local.url, f"http://evil.example:{port}") == 403
    assert ws_status(local.url, "http://127.0.0.1:1") == 403  # another port is another site
    assert ws_status(local.url, "null") == 403  # a sandboxed frame or a file:// page
    for own in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", f"http://[::1]:{port}"):
        assert ws_status(local.url, own) == 101, own
    assert ws_status(local.url, None) == 403  # a script: only with serve --allow-no-origin
    assert any("evil.example" in r for r in local.guard.refused)


def test_a_client_without_origin_is_accepted_only_when_allowed() -> None:
    pg = Playground(load_preset("paper-social"), port=0, allow_no_origin=True)
    try:
        assert ws_status(pg.url, None) == 101
        assert ws_status(pg.url, "http://evil.example") == 403  # a page's Origin still counts
    finally:
        pg.close()


def test_a_foreign_host_is_refused_as_jupyter_refuses_it(local: Playground) -> None:
    """DNS rebinding: a foreign site's name, pointed at 127.0.0.1, would let its page read the
    playground's pages and status. A loopback server answers loopback names only."""
    port = local.port
    for own in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
        assert http_status(port, own) == 200, own
        assert http_status(port, own, "/_status.json") == 200, own
    for foreign in (
        f"evil.example:{port}",
        "evil.example",
        f"127.0.0.1:{port + 1}",
        f"127.0.0.1.nip.io:{port}",
        f"localhost.evil.example:{port}",
        None,
    ):
        assert http_status(port, foreign) == 403, foreign
        assert http_status(port, foreign, "/_status.json") == 403, foreign
    upgrade = ws_status(local.url, f"http://127.0.0.1:{port}", Host=f"evil.example:{port}")
    assert upgrade == 403
    assert any("evil.example" in r for r in local.guard.refused)


def test_a_server_on_every_interface_answers_ip_literals_not_names() -> None:
    pg = Playground(load_preset("paper-social"), host="0.0.0.0", port=0, require_token=False)
    try:
        assert http_status(pg.port, f"192.0.2.7:{pg.port}") == 200  # the address typed
        assert http_status(pg.port, f"localhost:{pg.port}") == 200
        assert http_status(pg.port, f"evil.example:{pg.port}") == 403
    finally:
        pg.close()


def test_a_foreign_page_gets_no_session(local: Playground) -> None:
    with pytest.raises(InvalidStatus):
        ProtocolClient(local.url, origin="http://evil.example")
    time.sleep(0.5)
    assert local.views == {}
    client = ProtocolClient(local.url, origin=f"http://127.0.0.1:{local.port}")
    support.wait_until(lambda: local.views, "a session for the page's own origin", 60)
    client.close()


def test_allowed_origins_follow_the_host_given() -> None:
    guard = WebSocketGuard("10.1.2.3", port=8080)
    assert guard.allowed_origins() == {
        "http://127.0.0.1:8080", "http://localhost:8080", "http://[::1]:8080",
        "http://10.1.2.3:8080",
    }  # fmt: skip
    assert "http://[fe80::1]:9" in WebSocketGuard("fe80::1", port=9).allowed_origins()


def test_off_loopback_a_token_is_required_on_the_page_and_the_websocket(exposed) -> None:
    pg = exposed
    token = pg.guard.token
    assert token and len(token) >= 32 and f"/?token={token}" in pg.url
    bare = f"http://127.0.0.1:{pg.port}/"
    origin = f"http://127.0.0.1:{pg.port}"
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(bare, timeout=10)
    assert info.value.code == 403 and b"token" in info.value.read()
    with urllib.request.urlopen(f"{bare}?token={token}", timeout=10) as page:
        assert page.status == 200
        cookie = page.headers["Set-Cookie"]
    assert f"={token}" in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert ws_status(bare, origin) == 403  # no token
    assert ws_status(f"{bare}?token=wrong", origin) == 403
    assert ws_status(f"{bare}?token={token}", origin) == 101
    assert ws_status(bare, origin, Cookie=cookie.split(";")[0]) == 101  # what the page sends
    assert ws_status(f"{bare}?token={token}", "http://evil.example") == 403  # Origin still holds


def test_the_no_token_choice_is_explicit() -> None:
    pg = Playground(load_preset("paper-social"), host="0.0.0.0", port=0, require_token=False)
    try:
        assert pg.guard.token is None and "?token" not in pg.url
        assert any("--no-token" in line for line in pg.messages())
        assert ws_status(f"http://127.0.0.1:{pg.port}/", f"http://127.0.0.1:{pg.port}") == 101
    finally:
        pg.close()


def test_an_oversized_message_closes_that_connection(local: Playground) -> None:
    assert MAX_MESSAGE_BYTES <= 2 * 2**20  # well below viser's 50 MB
    url = local.url.replace("http://", "ws://")
    own = f"http://127.0.0.1:{local.port}"
    with connect(url, subprotocols=[SUBPROTOCOL], max_size=None, origin=own) as ws:  # type: ignore[arg-type]
        ws.send(b"\x00" * (MAX_MESSAGE_BYTES + 1))
        with pytest.raises(ConnectionClosed) as info:
            for _ in range(100_000):
                ws.recv(timeout=30)
    assert info.value.rcvd is not None and info.value.rcvd.code == 1009  # message too big
    # the server is still there for everyone else
    assert ws_status(local.url, f"http://127.0.0.1:{local.port}") == 101


@pytest.fixture
def large() -> Iterator[Playground]:
    """1000 UAVs: frames large enough to fill a silent reader's socket buffers within a second
    (200 UAVs took about three, five UAVs about ten)."""
    data = load_preset("paper-social").model_dump(mode="json")
    data["uavs"] = [{**data["uavs"][0], "initial": None, "shape": [0.0, 1.5 * i, 0.0]}
                    for i in range(1000)]  # fmt: skip
    data["position_edges"] = [[i, i + 1] for i in range(999)]
    pg = Playground(Scenario.model_validate(data), port=0)
    yield pg
    pg.close()


def test_a_client_that_stops_reading_is_dropped_and_its_session_freed(large) -> None:
    local = large
    local.guard.send_timeout = 0.5
    sock = hostile_clients.silent_tab(local.port, rcvbuf=4096)  # fills up fast
    support.wait_until(lambda: local.views, "a session for the silent client", 60)
    session = next(iter(local.views.values())).session
    # it never reads again: the server's buffers fill, a send stalls, the client is dropped
    support.wait_until(lambda: local.guard.dropped >= 1, "the slow reader dropped", 120)
    support.wait_until(lambda: not local.views, "its session freed", 30)
    support.wait_until(lambda: not session.alive, "its simulation stopped", 30)
    sock.close()


def test_an_unbindable_address_fails_at_once() -> None:
    start = time.monotonic()
    with pytest.raises(OSError, match=r"cannot listen on 192\.0\.2\.1"):
        Playground(load_preset("paper-social"), host="192.0.2.1", port=0)
    assert time.monotonic() - start < 10
    with pytest.raises(OSError, match="cannot resolve"):
        Playground(load_preset("paper-social"), host="no-such-host.invalid", port=0)


# ---- the rate a connection is read at -------------------------------------------------------
def read(pace: security.ReadPace, times: list[float], gap_waited: bool) -> list[float]:
    """The waits a ReadPace asks for messages at ``times``; ``gap_waited``: the read waited
    for each message as long as the gap before it (the peer is not ahead), else none."""
    waits, last = [], times[0]
    for t in times:
        waits.append(pace.wait(t, t - last if gap_waited else 0.0))
        last = t
    return waits


def test_a_connection_under_its_rate_is_never_held_and_a_burst_is_free() -> None:
    pace = security.ReadPace(rate=300.0, flood_s=5.0)
    steady = [i / 200.0 for i in range(200 * 20)]  # 200 a second for 20 s
    assert max(read(pace, steady, gap_waited=True)) == 0.0 and not pace.flooding
    burst = [30.0] * 300  # a page's first messages, all at once
    assert max(read(pace, burst, gap_waited=False)) == 0.0 and not pace.flooding


def test_a_connection_over_its_rate_waits_for_it_and_is_flooding_only_after_flood_s() -> None:
    pace = security.ReadPace(rate=100.0, flood_s=5.0)
    t, waits = 0.0, []
    while not pace.flooding:  # a peer always ahead: each read finds the next message there
        waits.append(pace.wait(t, 0.0))
        t += waits[-1]
    assert waits[:100] == [0.0] * 100  # the burst
    assert all(w == pytest.approx(0.01) for w in waits[100:])  # then one per 1/rate
    assert 5.0 < t - waits[-1] < 5.0 + 0.02  # ahead of the rate since the burst ran out, t = 0


def test_a_burst_over_the_rate_that_ends_is_not_a_flood() -> None:
    pace = security.ReadPace(rate=100.0, flood_s=5.0)
    t = 0.0
    for _ in range(3):  # 4 s ahead of the rate, then the reads wait for the peer again
        for _ in range(500):
            t += pace.wait(t, 0.0)
        for _ in range(50):
            t += 0.05
            pace.wait(t, 0.05)
    assert not pace.flooding
