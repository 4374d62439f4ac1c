"""A tab that floods the server with messages slows only itself, then is closed.

A real Playground; an observer tab in this process and a flooder tab in a process of its own
(a page, or a script, sending slider values and clicks as fast as its socket takes them).
The server reads the flooder no faster than security.MESSAGES_PER_S and closes it (1008,
with a reason) once it has stayed over that for security.FLOOD_S; meanwhile the observer
keeps receiving frames at nearly the rate it had before, the status page answers at once,
the flooder's slider is applied at most at panels/inputs.py's pace, (its clicks are read at the
read rate: test_gui_inputs has the click pace).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

import support
from formation_playground import load_preset
from formation_playground.app import viser_adapter
from formation_playground.app.panels import inputs
from formation_playground.app.server import security
from formation_playground.app.server.playground import Playground

pytestmark = [pytest.mark.slow, pytest.mark.alone]

TIMEOUT = 150.0
BASELINE_S = 5.0
FLOOD_S = 10.0  # how long the flooder floods, connecting again when closed

#: The flooder: a tab that sends values for the slider whose uuid it reads from its standard
#: input (and clicks a button) as fast as its socket takes them for the given seconds; closed,
#: it connects again and goes on, as viser's page does. It reads what it is sent all the while,
#: as a page does (one that stops reading is dropped: test_security's stalled reader). It
#: reports each connection: what it sent, for how long, and the close code and reason.
FLOODER = """
import asyncio, json, sys, time
import msgspec.msgpack, viser
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed
from protocol_client import page_origin

CAMERA = msgspec.msgpack.encode({
    "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0), "position": (-9.0, -7.0, -7.0),
    "fov": 1.0, "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800,
    "look_at": (0.0, 0.0, 0.0), "up_direction": (0.0, 0.0, -1.0),
})

def gui(uuid, value):
    return msgspec.msgpack.encode(
        {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}
    )

async def read(ws):  # a page reads what it is sent, however busy it is sending
    try:
        async for _ in ws:
            pass
    except ConnectionClosed:
        pass

async def flood(url, alpha, button, end, first):
    async with connect(
        url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"],
        origin=page_origin(url), max_size=None,
    ) as ws:
        reader = asyncio.create_task(read(ws))
        await ws.send(CAMERA)
        if first:
            print("connected", flush=True)
            alpha, button, seconds = (await asyncio.to_thread(sys.stdin.readline)).split()
            end = time.monotonic() + float(seconds)
        sent, start = 0, time.monotonic()
        try:
            while time.monotonic() < end:
                for _ in range(50):
                    await ws.send(gui(alpha, 1.0 + (sent % 100) / 100))
                    sent += 1
                await ws.send(gui(button, True))
        except Exception:  # closed by the server (websockets may fail on its own abort then)
            pass
        await asyncio.wait({reader}, timeout=5.0 if time.monotonic() < end else 0.1)
        report = {"sent": sent, "s": time.monotonic() - start, "code": ws.close_code,
                  "reason": ws.close_reason}
        return alpha, button, end, report

async def main(url):
    alpha, button, end, reports = None, None, None, []
    while end is None or time.monotonic() < end:
        alpha, button, end, report = await flood(url, alpha, button, end, not reports)
        reports.append(report)
    print(json.dumps(reports), flush=True)

asyncio.run(main(sys.argv[1]))
"""


def test_a_tab_flooding_gui_messages_slows_only_itself(tmp_path: Path) -> None:
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        observer, _ = support.open_tab(pg, TIMEOUT)
        frames, start = observer.frames, time.monotonic()
        time.sleep(BASELINE_S)
        baseline_hz = (observer.frames - frames) / (time.monotonic() - start)

        before = set(pg.views)
        devtools = Path(__file__).resolve().parents[2] / "devtools"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(devtools), *sys.path])}
        flooder = subprocess.Popen(
            [sys.executable, "-c", FLOODER, pg.url],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        try:
            assert flooder.stdout is not None and flooder.stdin is not None
            assert flooder.stdout.readline().strip() == "connected"
            ids = support.wait_until(lambda: set(pg.views) - before, "the flooder's tab", TIMEOUT)
            view = pg.views[next(iter(ids))]  # type: ignore[call-overload]
            applied: list[float] = []
            set_gains = view.session.set_gains
            view.session.set_gains = lambda change, **kw: (
                applied.append(time.monotonic()),
                set_gains(change, **kw),
            )
            alpha = viser_adapter.declaration(view.panel.gains.alpha_all).uuid
            # A button whose clicks do nothing to the run: it frames the flooder's camera.
            button = viser_adapter.declaration(view.panel.view.frame_button).uuid
            frames, start = observer.frames, time.monotonic()
            flooder.stdin.write(f"{alpha} {button} {FLOOD_S}\n")
            flooder.stdin.flush()

            status_s = []
            while time.monotonic() - start < FLOOD_S:
                t0 = time.monotonic()
                with urllib.request.urlopen(pg.url + "/_status.json", timeout=TIMEOUT) as r:
                    json.load(r)
                status_s.append(time.monotonic() - t0)
                time.sleep(0.5)
            flood_hz = (observer.frames - frames) / (time.monotonic() - start)
            reports = json.loads(flooder.stdout.readline())
            support.wait_until(lambda: view not in pg.views.values(), "its session to end", 30)
        finally:
            flooder.kill()
            flooder.wait()
        observer.close()
    finally:
        pg.close()

    # The flooder sent far over the rate until the server closed it, with a reason; and again.
    first = reports[0]
    assert first["code"] == 1008 and "messages a second" in first["reason"], reports
    assert first["sent"] > 2 * security.MESSAGES_PER_S * security.FLOOD_S, reports
    assert security.FLOOD_S < first["s"] < security.FLOOD_S + 5.0, reports
    assert len(reports) >= 2, "it did not connect again"
    assert flood_hz >= 0.8 * baseline_hz, (baseline_hz, flood_hz)
    assert max(status_s) < 1.0, status_s
    # At most the pace's rate (plus the first value, applied at once) over the time it ran.
    span = applied[-1] - applied[0]
    assert len(applied) <= 1 + span * inputs.UPDATES_PER_S * 1.05 + 1, (len(applied), span)
    print(
        f"frames {baseline_hz:.1f}/s before, {flood_hz:.1f}/s during; {reports}; "
        f"{len(applied)} values applied in {span:.1f} s; status {max(status_s):.3f} s"
    )
