"""Keeping the playground local: no share-URL tunnel, loud warnings when exposed, and a guard
on viser's HTTP and WebSocket handshakes (Origin check, token for non-loopback hosts, message
size cap, slow readers dropped), plus a fail-fast check that the address can be bound at all."""

from __future__ import annotations

import asyncio
import errno
import hmac
import http
import ipaddress
import json
import secrets
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser

from .. import viser_adapter

LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


def _is_ip_literal(name: str) -> bool:
    """An address typed as digits (never a DNS name, which a foreign site may rebind)."""
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class ShareUrlRefused:
    """Counts the share-URL requests refused (viser would open a public tunnel for any tab
    that asks; ``configure_theme(show_share_button=False)`` only hides the button)."""

    def __init__(self) -> None:
        self.refused = 0

    def count(self) -> None:
        self.refused += 1


def disable_share_url(server: viser.ViserServer) -> ShareUrlRefused:
    """Refuse every share-URL request the server gets, and count them."""
    refusal = ShareUrlRefused()
    viser_adapter.refuse_share_url(server, refusal.count)
    return refusal


def is_exposed(host: str) -> bool:
    return host not in LOCAL_HOSTS


def exposure_warning(host: str, token: bool = True) -> str | None:
    if not is_exposed(host):
        return None
    if token:
        return (
            f"warning: listening on {host}: anyone with the URL above (it holds a secret "
            "token) can open the playground and drive its simulations; share it only with "
            "them. Use --host 127.0.0.1 to keep it on this machine."
        )
    return (
        f"warning: listening on {host} with --no-token: anyone who can reach this address can "
        "open the playground and drive its simulations (there is no authentication). Use --host "
        "127.0.0.1 to keep it on this machine."
    )


# ---- the WebSocket and HTTP guard ---------------------------------------------------------------
# viser serves its page and WebSocket with websockets' ``serve(..., max_size=50 MB,
# process_request=viser_http_server)`` and no Origin check. Every request and upgrade of the
# Playground's server goes through ``WebSocketGuard.check`` first (viser_adapter.guard_handshakes
# puts it in front of viser's own), a connection's incoming messages are capped in size and
# read at most at a steady rate, and one that stops reading is aborted after ``send_timeout``
# (its disconnect frees its session).


#: Largest incoming WebSocket message, bytes. The playground's client sends GUI values and
#: camera poses (well under 10 kB); viser's own limit is 50 MB.
MAX_MESSAGE_BYTES = 1 * 2**20
#: A client whose socket accepts nothing for this long is dropped, s.
SEND_TIMEOUT = 10.0
#: Incoming messages read per second from one connection, after a burst of as many. A page
#: sends some 60 a second while a slider is dragged and as many for the camera; beyond the
#: rate its socket is read no faster, so a tab (or script) that floods waits on its own send
#: and costs the event loop, which serves every tab, only this many messages a second.
MESSAGES_PER_S = 300.0
#: A connection that stays over that rate this long is closed (code 1008, a reason given): by
#: then the messages it has queued would take longer to read than a tab should wait for them
#: (its keepalive reply waits behind them too).
FLOOD_S = 5.0


class ReadPace:
    """A token bucket of ``rate`` messages a second (``rate`` of burst) for one connection:
    ``wait(now, waited)``, when a message has been read (after ``waited`` s in the read), says
    how long to wait before the next read. ``flooding`` once the peer has been ahead of the
    rate for more than ``flood_s``: every read found its next message already there."""

    def __init__(self, rate: float, flood_s: float = FLOOD_S) -> None:
        self.rate, self.flood_s = rate, flood_s
        self._tokens, self._at = rate, None
        self._ahead_since: float | None = None
        self.flooding = False

    def wait(self, now: float, waited: float) -> float:
        at = now if self._at is None else self._at
        self._tokens = min(self.rate, self._tokens + (now - at) * self.rate) - 1.0
        self._at = now
        if waited >= 1.0 / self.rate:  # the read waited for the peer: it is not ahead
            self._ahead_since = None
        if self._tokens >= 0.0:
            return 0.0
        if self._ahead_since is None:
            self._ahead_since = now
        self.flooding = now - self._ahead_since > self.flood_s
        return -self._tokens / self.rate

    def reason(self) -> str:
        return f"more than {self.rate:g} messages a second for {self.flood_s:g} s"


async def _close_now(connection: Any, code: int, reason: str) -> None:
    """Send ``connection`` a close frame with ``reason`` and drop it without waiting for the
    peer's reply (it is queued behind the messages the peer has sent)."""
    closing = asyncio.ensure_future(connection.close(code, reason))
    await asyncio.wait({closing}, timeout=0.5)
    if connection.transport is not None:
        connection.transport.abort()
    await asyncio.wait({closing}, timeout=1.0)


TOKEN_COOKIE = "formation_playground_token"
#: The unlisted status page (plain text; behind the token like everything else).
STATUS_PATH = "/_status"


def new_token() -> str:
    return secrets.token_urlsafe(24)


def token_for(host: str, require_token: bool | None = None) -> str | None:
    """A new token, or None: ``require_token`` None means exactly when ``host`` is not
    loopback; False is ``serve --no-token``."""
    wanted = is_exposed(host) if require_token is None else require_token
    return new_token() if wanted else None


def _url_host(host: str) -> str:
    """A host as it appears in a URL: IPv6 literals in brackets."""
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


@dataclass
class WebSocketGuard:
    """What the server accepts: Origins, an optional token, message size, slow readers."""

    host: str
    token: str | None = None
    port: int | None = None  # set once the server is bound
    max_message_bytes: int = MAX_MESSAGE_BYTES
    send_timeout: float = SEND_TIMEOUT
    refused: list[str] = field(default_factory=list)  # reasons, for tests and logs
    dropped: int = 0  # connections dropped for not reading
    #: The text of the unlisted ``/_status`` page (open sessions and their rates), served
    #: behind the same token as the playground; None: no such page.
    status_page: Callable[[], str] | None = None
    #: The same as JSON (``/_status.json``), for scripts and the front of worker processes.
    status_json: Callable[[], dict] | None = None
    #: While it returns a text, a new tab is refused with HTTP 503 and that text: its page
    #: (``/``) and its WebSocket upgrade. For ``--shared``, where every connected tab gets the
    #: shared scene and panel, so a note inside the page would not keep it out.
    busy: Callable[[], str | None] | None = None
    #: Accept WebSocket upgrades that carry no Origin (``serve --allow-no-origin``): clients
    #: that are not browsers (scripts, load tests). A browser always sends one.
    allow_no_origin: bool = False
    messages_per_s: float = MESSAGES_PER_S
    paced: int = 0  # times a connection's reading waited for its rate
    flooded: int = 0  # connections closed for staying over it

    @property
    def cookie_name(self) -> str:
        return f"{TOKEN_COOKIE}_{self.port}"  # cookies are per host, not per port

    def allowed_origins(self) -> set[str]:
        """The page's own origins: loopback names and the --host address, on our port."""
        names = {"127.0.0.1", "localhost", "[::1]", _url_host(self.host)}
        if self.host in ("0.0.0.0", "::"):
            names.discard(_url_host(self.host))
        return {f"http://{name}:{self.port}" for name in names}

    def host_ok(self, host_header: str | None) -> bool:
        """Whether a request's Host header names this server: on a loopback address, only
        loopback names (a DNS name of a foreign site rebound to 127.0.0.1 is refused: DNS
        rebinding); with ``--host ADDR``, also ADDR; bound to every interface, also any IP
        literal (the address the user typed). The port must be the server's."""
        if not host_header:
            return False
        split = urlsplit(f"//{host_header}")
        try:
            name, port = split.hostname, split.port
        except ValueError:  # a port that is not a number
            return False
        if name is None or (port is not None and port != self.port):
            return False
        if port is None and self.port not in (None, 80):
            return False
        if name in LOCAL_HOSTS or name == self.host.lower():
            return True
        return self.host in ("0.0.0.0", "::") and _is_ip_literal(name)

    def _origin_ok(self, origin: str | None, host_header: str | None) -> bool:
        if origin is None:
            # Browsers always send Origin on a WebSocket upgrade: a client without one is a
            # script, accepted only where the server was told to (the token still applies).
            return self.allow_no_origin
        if origin in self.allowed_origins():
            return True
        # Bound to every interface (0.0.0.0): the page's origin is whatever address the user
        # typed. Accept it only where it is an IP literal equal to the Host header (a DNS name
        # could be rebound to this machine by a foreign site); the token is required there.
        if self.token is not None and host_header and origin == f"http://{host_header}":
            return _is_ip_literal(urlsplit(origin).hostname or "")
        return False

    def _token_ok(self, request: object) -> tuple[bool, bool]:
        """(token accepted, the token came in the URL: set the cookie)."""
        if self.token is None:
            return True, False
        query = parse_qs(urlsplit(request.path).query)  # type: ignore[attr-defined]
        given = query.get("token", [None])[0]
        if given is not None and hmac.compare_digest(given.encode(), self.token.encode()):
            return True, True
        cookies = SimpleCookie()
        try:
            cookies.load(request.headers.get("Cookie", ""))  # type: ignore[attr-defined]
        except Exception:  # a malformed Cookie header is just no cookie
            return False, False
        morsel = cookies.get(self.cookie_name)
        if morsel is not None and hmac.compare_digest(morsel.value.encode(), self.token.encode()):
            return True, False
        return False, False

    def check(self, connection: object, request: object) -> tuple[object | None, bool]:
        """(an HTTP 403 response, or None to go on; whether to set the token cookie)."""
        headers = request.headers  # type: ignore[attr-defined]
        hosts = headers.get_all("Host")
        if len(hosts) != 1 or not self.host_ok(hosts[0]):
            reason = f"request for host {', '.join(hosts)!r} refused: not this server's"
            self.refused.append(reason)
            return connection.respond(http.HTTPStatus.FORBIDDEN, reason + "\n"), False  # type: ignore[attr-defined]
        upgrade = headers.get("Upgrade", "").lower() == "websocket"
        origins = headers.get_all("Origin")
        if upgrade and (len(origins) > 1 or not self._origin_ok(*origins[:1] or [None], hosts[0])):
            reason = f"WebSocket from foreign origin {', '.join(origins) or None!r} refused"
            self.refused.append(reason)
            return connection.respond(http.HTTPStatus.FORBIDDEN, reason + "\n"), False  # type: ignore[attr-defined]
        ok, set_cookie = self._token_ok(request)
        if not ok:
            reason = "missing or wrong token"
            self.refused.append(reason)
            text = (
                "formation-playground: this server needs its token. Open the URL printed "
                "where it was started (it ends with ?token=...).\n"
            )
            return connection.respond(http.HTTPStatus.FORBIDDEN, text), False  # type: ignore[attr-defined]
        return None, set_cookie

    def wrap_process_request(self, original):
        def process_request(connection, request):
            refusal, set_cookie = self.check(connection, request)
            if refusal is not None:
                return refusal
            connection.protocol.max_message_size = self.max_message_bytes
            connection.recv = self._paced(connection)
            asyncio.get_running_loop().create_task(self._drop_if_stalled(connection))
            path = urlsplit(request.path).path
            upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
            if self.busy is not None and (upgrade or path in ("/", "/index.html")):
                text = self.busy()
                if text is not None:
                    response = connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, text)
                    response.headers["Retry-After"] = "30"
                    return response
            if self.status_page is not None and path == STATUS_PATH:
                return connection.respond(http.HTTPStatus.OK, self.status_page() + "\n")
            if self.status_json is not None and path == STATUS_PATH + ".json":
                response = connection.respond(
                    http.HTTPStatus.OK, json.dumps(self.status_json()) + "\n"
                )
                del response.headers["Content-Type"]  # Headers append: one, not two
                response.headers["Content-Type"] = "application/json; charset=utf-8"
                return response
            response = original(connection, request) if original is not None else None
            if set_cookie and response is not None and self.token is not None:
                response.headers["Set-Cookie"] = (
                    f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                )
            return response

        return process_request

    def _paced(self, connection: Any) -> Callable[..., Any]:
        """``connection.recv`` (viser's reader calls it for every message) at a ReadPace: while
        it waits, websockets stops reading the socket once its queue is full, and the sender's
        writes block. A connection still over its rate after ``FLOOD_S`` is closed (1008)."""
        recv, pace = connection.recv, ReadPace(self.messages_per_s)

        async def paced_recv(*args: Any, **kwargs: Any) -> Any:
            loop = asyncio.get_running_loop()
            start = loop.time()
            message = await recv(*args, **kwargs)
            wait = pace.wait(loop.time(), loop.time() - start)
            if wait > 0.0:
                self.paced += 1
                if pace.flooding:
                    self.flooded += 1
                    await _close_now(connection, 1008, pace.reason())
                    return await recv(*args, **kwargs)  # raises: the connection is closed
                await asyncio.sleep(wait)
            return message

        return paced_recv

    async def _drop_if_stalled(self, connection) -> None:
        """Abort ``connection`` once its peer has read nothing for ``send_timeout`` s: bytes
        wait in its transport's buffer and none has left it meanwhile (its buffers would
        otherwise grow without bound, and its session would never end). Ends with the
        connection."""
        loop = asyncio.get_running_loop()
        closed = asyncio.ensure_future(connection.wait_closed())
        waiting, since = 0, loop.time()
        while not closed.done():
            await asyncio.wait({closed}, timeout=min(1.0, self.send_timeout / 4))
            transport = connection.transport
            if closed.done() or transport is None:
                return
            pending = transport.get_write_buffer_size()
            if pending == 0 or pending < waiting:  # it reads: the buffer drained meanwhile
                waiting, since = pending, loop.time()
            elif loop.time() - since >= self.send_timeout:
                self.dropped += 1
                transport.abort()
                return
            else:
                waiting = pending


def guarded_viser_server(guard: WebSocketGuard, **server_kwargs: object) -> viser.ViserServer:
    """A ViserServer whose page and WebSocket go through ``guard`` (Origin, token, message
    size, slow readers); its start-up banner (with the bare URL) is not printed."""
    with viser_adapter.quiet():
        server = viser.ViserServer(**server_kwargs)  # type: ignore[arg-type]
    viser_adapter.quiet_server_thread(server)
    viser_adapter.guard_handshakes(server, guard.wrap_process_request)
    guard.port = server.get_port()
    return server


def check_bindable(host: str, port: int) -> None:
    """Fail fast (OSError with a plain reason) when ``host`` cannot be bound at all; viser would
    try 1000 ports on it and never report. A port in use is fine: viser moves to the next."""
    try:
        infos = socket.getaddrinfo(host, port or None, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise OSError(f"cannot resolve host {host!r}: {exc.strerror}") from exc
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return
            raise OSError(
                f"cannot listen on {host}:{port}: {exc.strerror} (is {host} an address of this "
                "machine?)"
            ) from exc
