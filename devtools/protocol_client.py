"""A headless viser tab: a websocket client speaking viser's protocol (tests, load tests).

It connects with the ``viser-v<version>`` subprotocol, counts the frames the server sends
(without decoding them) and sends client messages (GUI updates, button clicks, any message
type by name) as msgpack, the way the browser client does.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

import msgspec.msgpack
import viser
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from formation_playground.app import viser_adapter

#: ``origin`` of a client that speaks as the page would: the URL's scheme, host and port.
PAGE = "page"


def page_origin(url: str) -> str:
    """The Origin a page loaded from ``url`` sends."""
    parts = urlsplit(url.replace("ws://", "http://"))
    return f"http://{parts.netloc}"


class ProtocolClient:
    def __init__(
        self, url: str, timeout: float = 10.0, origin: str | None = PAGE, **connect_options: Any
    ) -> None:
        """``origin``: the Origin header (the page's own, as a browser sends; None: none, as a
        script, which a server refuses unless told to)."""
        ws_url = url.replace("http://", "ws://")
        if origin == PAGE:
            origin = page_origin(url)
        self.ws = connect(
            ws_url,
            subprotocols=[f"viser-v{viser.__version__}"],
            open_timeout=timeout,
            max_size=None,
            origin=origin,  # type: ignore[arg-type]
            **connect_options,
        )
        self.frames = 0
        self.bytes = 0
        self.last_frame = time.monotonic()
        self.closed = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        # Viser counts a tab as connected after its first camera message.
        self.send(
            "ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(-9.0, -7.0, -7.0),
            fov=1.0, near=0.01, far=1000.0, image_height=600, image_width=800,
            look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, -1.0),
        )  # fmt: skip

    def _read(self) -> None:
        try:
            for message in self.ws:
                self.frames += 1
                self.bytes += len(message)
                self.last_frame = time.monotonic()
        except (ConnectionClosed, OSError):
            pass
        self.closed = True

    def send(self, type_name: str, **fields: Any) -> None:
        self.ws.send(msgspec.msgpack.encode({"type": type_name, **fields}))

    def set_value(self, handle: Any, value: Any) -> None:
        """What a tab sends when the user moves a slider, ticks a box or picks an option."""
        self.send(
            "GuiUpdateMessage",
            uuid=viser_adapter.declaration(handle).uuid,
            updates={"value": value},
        )

    def click(self, handle: Any) -> None:
        self.send(
            "GuiUpdateMessage", uuid=viser_adapter.declaration(handle).uuid, updates={"value": True}
        )

    def close(self) -> None:
        self.ws.close()
        self._thread.join(timeout=5)

    def __enter__(self) -> ProtocolClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_until(
    condition: Callable[[], object], what: str, timeout: float, poll: float = 0.05
) -> object:
    """Poll ``condition`` until it is truthy; fail with ``what`` after ``timeout`` seconds.

    A deadline for something to happen at all (a live server, a browser), not a speed check.
    """
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for: {what}")


def fly_to(session: object, seconds: float, timeout: float = 120.0) -> None:
    """Pause ``session``, restart it, and step it to ``seconds`` of simulated time on its own
    thread: exactly there, however loaded the machine (a click can take seconds there)."""
    session.pause()  # type: ignore[attr-defined]
    wait_until(lambda: not session.status.running, "paused", timeout)  # type: ignore[attr-defined]
    session.reset()  # type: ignore[attr-defined]
    wait_until(lambda: session.status.t == 0.0, "t = 0", timeout)  # type: ignore[attr-defined]
    session.call(lambda sim: sim.step(round(seconds / sim.dt)), 0)  # type: ignore[attr-defined]
    wait_until(lambda: abs(session.status.t - seconds) < 0.05, f"t = {seconds} s", timeout)  # type: ignore[attr-defined]


def open_tab(pg: object, timeout: float = 150.0) -> tuple[object, object]:
    """A protocol tab on Playground ``pg`` and its SessionView, once its simulation runs (the
    first step may compile the core: the deadline is generous)."""
    before = set(pg.views)  # type: ignore[attr-defined]
    client = ProtocolClient(pg.url)  # type: ignore[attr-defined]
    ids = wait_until(lambda: set(pg.views) - before, "a session for the new tab", timeout)  # type: ignore[attr-defined]
    view = pg.views[next(iter(ids))]  # type: ignore[attr-defined, arg-type]
    wait_until(lambda: view.session.status.t > 0.1, "the simulation to run", timeout)
    return client, view
