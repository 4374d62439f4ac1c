"""Tabs that misbehave, for the server guard's tests and benchmark.

- :func:`silent_tab`: a raw socket that opens the WebSocket as a page does, sends its first
  camera message and then never reads again.
- :func:`flood`: a tab that sends GUI values (and clicks) as fast as its socket takes them,
  reading what it is sent meanwhile as a page does; closed, it connects again, as viser's page
  does. Run it in a process of its own (``python hostile_clients.py URL``: it prints
  ``connected``, reads ``UUID BUTTON_UUID SECONDS`` from its standard input, floods, and
  prints a JSON list of its connections: messages sent, seconds, close code and reason).
- :func:`measure_flood`, :func:`measure_silent_drop`: what the server does with them, as
  figures (tests/app/test_input_flood.py and test_security.py hold them to the promises;
  benchmarks/server_guard.py prints them).
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import struct
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass
from typing import Any

import msgspec.msgpack
import viser
from protocol_client import open_tab, page_origin, wait_until
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from formation_playground.app import viser_adapter

SUBPROTOCOL = f"viser-v{viser.__version__}"
CAMERA = {
    "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0), "position": (-9.0, -7.0, -7.0),
    "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800,
    "look_at": (0.0, 0.0, 0.0), "up_direction": (0.0, 0.0, -1.0),
}  # fmt: skip


def client_frame(payload: bytes) -> bytes:
    """One masked binary WebSocket frame, as a client sends it (RFC 6455, 5.2)."""
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x82]) + (
        bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack("!H", n)
    )
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def silent_tab(port: int, rcvbuf: int | None = None) -> socket.socket:
    """A tab on 127.0.0.1:``port`` that has connected and will read nothing more
    (``rcvbuf``: its socket's receive buffer, bytes; None: the system's, which grows)."""
    sock = socket.socket()
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
        f"Origin: http://127.0.0.1:{port}\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n".encode()
    )
    response = b""
    while b"\r\n\r\n" not in response:
        response += sock.recv(1)
    if not response.startswith(b"HTTP/1.1 101"):
        raise ConnectionError(response.decode(errors="replace").splitlines()[0])
    sock.sendall(client_frame(msgspec.msgpack.encode(CAMERA)))
    return sock


def _gui(uuid: str, value: Any) -> bytes:
    return msgspec.msgpack.encode(
        {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}
    )


async def _read(ws: Any) -> None:
    try:
        async for _ in ws:
            pass
    except ConnectionClosed:
        pass


async def _connection(url: str, job: dict[str, Any]) -> dict[str, Any]:
    async with connect(
        url.replace("http://", "ws://"), subprotocols=[SUBPROTOCOL],
        origin=page_origin(url), max_size=None,  # type: ignore[arg-type]
    ) as ws:  # fmt: skip
        reader = asyncio.create_task(_read(ws))
        await ws.send(msgspec.msgpack.encode(CAMERA))
        if "end" not in job:  # the first connection: told what to send once connected
            print("connected", flush=True)
            alpha, button, seconds = (await asyncio.to_thread(sys.stdin.readline)).split()
            job.update(alpha=alpha, button=button, end=time.monotonic() + float(seconds))
        sent, start = 0, time.monotonic()
        try:
            while time.monotonic() < job["end"]:
                for _ in range(50):
                    await ws.send(_gui(job["alpha"], 1.0 + (sent % 100) / 100))
                    sent += 1
                await ws.send(_gui(job["button"], True))
        except Exception:  # closed by the server (websockets may fail on its own abort then)
            pass
        await asyncio.wait({reader}, timeout=5.0 if time.monotonic() < job["end"] else 0.1)
        return {"sent": sent, "s": time.monotonic() - start, "code": ws.close_code,
                "reason": ws.close_reason}  # fmt: skip


async def flood(url: str) -> list[dict[str, Any]]:
    """Flood ``url`` as the module's docstring says; each connection's report."""
    job: dict[str, Any] = {}
    reports = [await _connection(url, job)]
    while time.monotonic() < job["end"]:
        reports.append(await _connection(url, job))
    return reports


# ---- measured against a Playground in this process -------------------------------------------
@dataclass
class FloodFigures:
    baseline_hz: float  # messages per second an observer tab received before the flood
    flood_hz: float  # ... and during it
    connections: list[dict[str, Any]]  # the flooder's, as flood() reports them
    applied: list[float]  # when the flooder's first session applied a value (monotonic s)
    status_s: list[float]  # how long /_status.json took, polled during the flood


def measure_flood(pg: Any, flood_s: float = 10.0, baseline_s: float = 5.0) -> FloodFigures:
    """An observer tab here and a flooder in a process of its own on Playground ``pg``."""
    observer, _ = open_tab(pg)
    frames, start = observer.frames, time.monotonic()
    time.sleep(baseline_s)
    baseline_hz = (observer.frames - frames) / (time.monotonic() - start)
    before = set(pg.views)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    flooder = subprocess.Popen(
        [sys.executable, __file__, pg.url],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        assert flooder.stdout is not None and flooder.stdin is not None
        if flooder.stdout.readline().strip() != "connected":
            raise RuntimeError("the flooder did not connect")
        ids = wait_until(lambda: set(pg.views) - before, "the flooder's tab", 60)
        view = pg.views[next(iter(ids))]
        applied: list[float] = []
        set_gains = view.session.set_gains
        view.session.set_gains = lambda change, **kw: (
            applied.append(time.monotonic()),
            set_gains(change, **kw),
        )
        alpha = viser_adapter.declaration(view.panel.gains.alpha_all).uuid
        # A button whose clicks do nothing to the run: it frames the flooder's own camera.
        button = viser_adapter.declaration(view.panel.view.frame_button).uuid
        frames, start = observer.frames, time.monotonic()
        flooder.stdin.write(f"{alpha} {button} {flood_s}\n")
        flooder.stdin.flush()
        status_s = []
        while time.monotonic() - start < flood_s:
            t0 = time.monotonic()
            with urllib.request.urlopen(pg.url + "/_status.json", timeout=60) as response:
                json.load(response)
            status_s.append(time.monotonic() - t0)
            time.sleep(0.5)
        flood_hz = (observer.frames - frames) / (time.monotonic() - start)
        connections = json.loads(flooder.stdout.readline())
        wait_until(lambda: view not in pg.views.values(), "its session to end", 30)
    finally:
        flooder.kill()
        flooder.wait()
        observer.close()
    return FloodFigures(baseline_hz, flood_hz, connections, applied, status_s)


def measure_silent_drop(pg: Any, rcvbuf: int | None = None, timeout: float = 120.0) -> float:
    """Seconds from a silent tab's first message until ``pg`` dropped it and freed its session."""
    before = set(pg.views)
    sock = silent_tab(pg.port, rcvbuf)
    start = time.monotonic()
    try:
        wait_until(lambda: set(pg.views) - before, "a session for the silent tab", 60)
        wait_until(lambda: set(pg.views) <= before, "the silent tab dropped", timeout)
        return time.monotonic() - start
    finally:
        sock.close()


if __name__ == "__main__":
    print(json.dumps(asyncio.run(flood(sys.argv[1]))), flush=True)
