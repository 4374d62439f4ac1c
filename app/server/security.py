"""Keeping the playground local: no share-URL tunnel, loud warnings when exposed, and a guard
on viser's WebSocket server (Origin check, token for non-loopback hosts, message size cap,
slow readers dropped), plus a fail-fast check that the address can be bound at all."""

from __future__ import annotations

import asyncio
import errno
import hmac
import http
import ipaddress
import json
import secrets
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

import viser
import websockets.asyncio.server as _ws_server
import websockets.exceptions
from viser import _messages

from .banner import quiet_viser

LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


class ShareUrlRefused:
    """Replaces viser's ``request_share_url`` handler: counts requests, opens nothing.

    Viser registers a handler that opens a public tunnel when any tab sends
    ``ShareUrlRequest``; ``configure_theme(show_share_button=False)`` only hides the button.
    """

    def __init__(self) -> None:
        self.refused = 0

    def __call__(self, client_id: object, message: object) -> None:
        self.refused += 1


def disable_share_url(server: viser.ViserServer) -> ShareUrlRefused:
    """Remove viser's share-URL handlers and make the server-side method a no-op."""
    ws = server._websock_server
    for message in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        if message in ws._incoming_handlers:
            ws.unregister_handler(message)
    refusal = ShareUrlRefused()
    ws.register_handler(_messages.ShareUrlRequest, refusal)

    def refuse(*args: object, **kwargs: object) -> None:
        refusal.refused += 1
        return None

    # Belt and braces: anything that still calls the method gets nothing either.
    server.request_share_url = refuse  # type: ignore[method-assign]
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
# Viser 1.1.1 starts its server with websockets' ``serve(..., max_size=50 MB,
# process_request=viser_http_server)`` and no Origin check (see shared/notes/viser.md). The guard
# wraps that one call while the Playground builds its ViserServer: every upgrade and page request
# goes through ``WebSocketGuard.check`` first, incoming messages are capped, and a connection that
# stops reading is aborted after ``send_timeout`` (its disconnect frees its session).


#: Largest incoming WebSocket message, bytes. The playground's client sends GUI values and
#: camera poses (well under 10 kB); viser's own limit is 50 MB.
MAX_MESSAGE_BYTES = 1 * 2**20
#: A client whose socket accepts nothing for this long is dropped, s.
SEND_TIMEOUT = 10.0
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

    @property
    def cookie_name(self) -> str:
        return f"{TOKEN_COOKIE}_{self.port}"  # cookies are per host, not per port

    def allowed_origins(self) -> set[str]:
        """The page's own origins: loopback names and the --host address, on our port."""
        names = {"127.0.0.1", "localhost", "[::1]", _url_host(self.host)}
        if self.host in ("0.0.0.0", "::"):
            names.discard(_url_host(self.host))
        return {f"http://{name}:{self.port}" for name in names}

    def _origin_ok(self, origin: str | None, host_header: str | None) -> bool:
        if origin is None:
            # Browsers always send Origin on a WebSocket upgrade; a client without one is not
            # a web page, so it cannot be a cross-site attack (the token still applies).
            return True
        if origin in self.allowed_origins():
            return True
        # Bound to every interface (0.0.0.0): the page's origin is whatever address the user
        # typed. Accept it only where it is an IP literal equal to the Host header (a DNS name
        # could be rebound to this machine by a foreign site); the token is required there.
        if self.token is not None and host_header and origin == f"http://{host_header}":
            name = urlsplit(origin).hostname or ""
            try:
                ipaddress.ip_address(name)
                return True
            except ValueError:
                return False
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
        upgrade = headers.get("Upgrade", "").lower() == "websocket"
        if upgrade and not self._origin_ok(headers.get("Origin"), headers.get("Host")):
            reason = f"WebSocket from foreign origin {headers.get('Origin')!r} refused"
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

    def connection_class(self) -> type:
        guard = self

        class SlowReaderDropping(_ws_server.ServerConnection):
            """A connection whose ``send`` gives up, and aborts, when the peer stops reading:
            its buffers would otherwise grow without bound."""

            async def send(self, message, text=None):
                try:
                    await asyncio.wait_for(super().send(message, text=text), guard.send_timeout)
                except TimeoutError:
                    guard.dropped += 1
                    self.transport.abort()
                    raise websockets.exceptions.ConnectionClosedError(None, None) from None

        return SlowReaderDropping


_original_serve = _ws_server.serve
_guard_for_next_server: WebSocketGuard | None = None
_build_lock = threading.Lock()


def _guarded_serve(*args, **kwargs):
    guard = _guard_for_next_server
    if guard is not None:
        kwargs["process_request"] = guard.wrap_process_request(kwargs.get("process_request"))
        kwargs["max_size"] = guard.max_message_bytes
        kwargs["create_connection"] = guard.connection_class()
    return _original_serve(*args, **kwargs)


def guarded_viser_server(guard: WebSocketGuard, **server_kwargs: object) -> viser.ViserServer:
    """A ViserServer whose WebSocket server applies ``guard`` (Origin, token, size, slow
    readers). Viser calls websockets' ``serve`` from its own thread while the constructor waits
    for it, so the wrapper is in force exactly for this server's start."""
    global _guard_for_next_server
    with _build_lock:
        _ws_server.serve = _guarded_serve  # type: ignore[assignment]
        _guard_for_next_server = guard
        try:
            with quiet_viser():  # its banner has the bare URL; the playground prints its own
                server = viser.ViserServer(**server_kwargs)  # type: ignore[arg-type]
        finally:
            _guard_for_next_server = None
            _ws_server.serve = _original_serve  # type: ignore[assignment]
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
