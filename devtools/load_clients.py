"""Many headless tabs in one asyncio loop: the clients of the classroom load test.

Each tab is a WebSocket client of viser's protocol (subprotocol ``viser-v<version>``): it sends
the camera message a browser sends on connect, reads every frame the server sends, and counts
the *scene updates* among them: frames (message windows) that move the UAV bodies, i.e. carry a
``SceneNodeUpdateMessage`` for a node ending in ``/uavs`` with ``batched_positions``. Run it in
its own process so the clients' CPU is not counted as the server's:

    python devtools/load_clients.py URL --tabs 40 --seconds 10 --settle 5

It prints one JSON object: per tab, scene updates/s and frames/s over the measured window
(after ``--settle`` seconds), bytes received and whether the tab was refused or dropped.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable
from dataclasses import asdict, dataclass

import msgspec.msgpack
import viser
import websockets.asyncio.client as ws_client
import zstandard
from protocol_client import page_origin

CAMERA = {
    "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
    "position": (-9.0, -7.0, -7.0), "fov": 1.0, "near": 0.01, "far": 1000.0,
    "image_height": 600, "image_width": 800, "look_at": (0.0, 0.0, 0.0),
    "up_direction": (0.0, 0.0, -1.0),
}  # fmt: skip


def window_messages(frame: bytes, decompressor: zstandard.ZstdDecompressor) -> list[dict]:
    """The messages of one server frame (viser 1.1.1 wire format: two little-endian u64
    sizes, the zstd-compressed msgpack window, then raw binary buffers, left undecoded)."""
    size = int.from_bytes(frame[0:8], "little")
    compressed = int.from_bytes(frame[8:16], "little")
    inner = decompressor.decompress(frame[16 : 16 + compressed], max_output_size=size)
    return list(msgspec.msgpack.decode(inner).get("messages", ()))


def moves_bodies(messages: list[dict]) -> bool:
    return any(
        m.get("type") == "SceneNodeUpdateMessage"
        and str(m.get("name", "")).endswith("/uavs")
        and "batched_positions" in (m.get("updates") or {})
        for m in messages
    )


@dataclass
class TabCount:
    tab: int
    scene_updates: int = 0  # in the measured window
    frames: int = 0  # in the measured window
    bytes: int = 0  # in the measured window
    total_frames: int = 0
    first_text: str = ""  # the first markdown the tab was shown (a "server busy" note)
    refused: str = ""  # why the connection failed or closed, if it did
    scene_updates_per_s: float = 0.0
    frames_per_s: float = 0.0


async def run_tab(url: str, count: TabCount, start: float, stop: float, origin: str | None):
    origin = origin or page_origin(url)  # a page's own, as a browser sends
    decompressor = zstandard.ZstdDecompressor()
    try:
        async with ws_client.connect(
            url.replace("http://", "ws://"),
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
            open_timeout=30,
            origin=origin,  # type: ignore[arg-type]
        ) as ws:
            await ws.send(msgspec.msgpack.encode(CAMERA))
            while True:
                left = stop - time.monotonic()
                if left <= 0:
                    return
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=left)
                except TimeoutError:
                    return
                assert isinstance(frame, bytes)
                count.total_frames += 1
                messages = window_messages(frame, decompressor)
                if not count.first_text:
                    for m in messages:
                        props = m.get("props") or {}
                        if isinstance(props, dict) and "_markdown" in props:
                            count.first_text = str(props["_markdown"])[:200]
                            break
                if time.monotonic() >= start:
                    count.frames += 1
                    count.bytes += len(frame)
                    count.scene_updates += moves_bodies(messages)
    except Exception as exc:  # a refused or dropped tab is a result, not a crash
        count.refused = f"{type(exc).__name__}: {exc}"[:200]


async def run_tabs(
    url: str,
    tabs: int,
    seconds: float,
    settle: float,
    origin: str | None,
    stagger: float,
    enough: Callable[[list[TabCount]], bool] | None = None,
) -> list[TabCount]:
    """The tabs' counts after ``settle + seconds``, or as soon as ``enough(counts)`` holds (a
    test that waits for an event, not a rate; the rates are then per ``seconds`` all the
    same, so leave them unread)."""
    counts = [TabCount(k) for k in range(tabs)]
    t0 = time.monotonic()
    start, stop = t0 + settle, t0 + settle + seconds
    tasks = []
    for c in counts:
        tasks.append(asyncio.create_task(run_tab(url, c, start, stop, origin)))
        await asyncio.sleep(stagger)
    if enough is not None:
        while not all(t.done() for t in tasks) and not enough(counts):
            await asyncio.sleep(0.05)
        for t in tasks:
            t.cancel()  # leaves its connection through ``async with``: closed cleanly
    await asyncio.gather(*tasks, return_exceptions=True)
    for c in counts:
        c.scene_updates_per_s = c.scene_updates / seconds
        c.frames_per_s = c.frames / seconds
    return counts


def spawn(url: str, tabs: int, seconds: float, settle: float) -> subprocess.Popen:
    """This module's tabs in a process of their own (their CPU is not the server's); read
    their counts with :func:`counts_of`."""
    return subprocess.Popen(
        [sys.executable, __file__, url, "--tabs", str(tabs), "--seconds", str(seconds),
         "--settle", str(settle)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip


def counts_of(process: subprocess.Popen, timeout: float) -> list[dict]:
    """The per-tab counts (TabCount as dicts) the process of :func:`spawn` prints."""
    out, _ = process.communicate(timeout=timeout)
    return json.loads(out)


def simulation_clocks(url: str) -> dict[str, float]:
    """Every simulation's clock (s) from ``/_status.json`` at ``url`` (a front: every worker's,
    named ``worker/session``)."""
    with urllib.request.urlopen(url.rstrip("/") + "/_status.json", timeout=10) as response:
        page = json.loads(response.read())
    return {f"{w['worker']}/{s['name']}": s["t"] for w in page["workers"]
            for s in w["simulations"]}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url")
    p.add_argument("--tabs", type=int, default=10)
    p.add_argument("--seconds", type=float, default=10.0, help="measured window (s)")
    p.add_argument("--settle", type=float, default=5.0, help="wait before measuring (s)")
    p.add_argument("--stagger", type=float, default=0.02, help="between two connects (s)")
    p.add_argument("--origin", default=None, help="Origin header (default: the page's own)")
    args = p.parse_args()
    counts = asyncio.run(
        run_tabs(args.url, args.tabs, args.seconds, args.settle, args.origin, args.stagger)
    )
    print(json.dumps([asdict(c) for c in counts]))


if __name__ == "__main__":
    main()
