"""Load test: 20 concurrent tabs (protocol clients) for 20 s, then memory and threads return.

Each tab must keep receiving frames, its simulation must keep advancing, and a GUI change
sent at the end must reach its session. After the tabs close, every session thread is gone,
no Session object survives, and the process's resident memory has not grown from one round
of 20 tabs to the next.
"""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Callable

import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.app.session.session import Session

# Half a minute of 20 live tabs: outside the fast tier. Not ``alone``: it checks that every tab
# stays live and the memory comes back, not a rate (test_app_classroom's ten tabs do that).
pytestmark = pytest.mark.slow

TABS = 20
DURATION = 20.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = 120.0) -> object:
    return support.wait_until(condition, what, timeout)


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def sessions_alive() -> int:
    return sum(isinstance(o, Session) for o in gc.get_objects())


def all_sessions_freed() -> bool:
    """After a collection, no Session is left. A GUI callback still finishing on viser's thread
    pool may hold the last reference for a moment after its tab closed, hence the polling."""
    gc.collect()
    return sessions_alive() == 0


def sim_threads(pg: Playground) -> int:
    """Threads of sessions: their validation workers, and a sim thread of their own if they had
    one (the playground's one scheduler thread that runs every session's turns stays)."""
    return sum(
        t.name.endswith(("-sim", "-worker")) and t is not pg.scheduler.thread
        for t in threading.enumerate()
    )


def run_round(pg: Playground, duration: float) -> dict[str, float]:
    clients = [ProtocolClient(pg.url) for _ in range(TABS)]
    wait_until(lambda: len(pg.views) == TABS, f"{TABS} sessions")
    views = list(pg.views.values())
    start_t = {id(v): v.session.status.t for v in views}
    time.sleep(duration)
    # Responsive: every tab still receives frames and its simulation advanced.
    now = time.monotonic()
    stale = [c for c in clients if now - c.last_frame > 5.0 or c.closed]
    assert not stale, f"{len(stale)} tabs stopped receiving frames"
    advanced = [v.session.status.t - start_t[id(v)] for v in views]
    assert min(advanced) > 0.0, "a simulation stopped advancing"
    # ... and a GUI change sent now reaches every session.
    # A tab's message only reaches its own panel (uuids are per tab), and which view belongs
    # to which client is not known here: each client sends to every panel's uuid.
    for client in clients:
        for view in views:
            client.set_value(view.panel.run.speed, "2×")
    wait_until(lambda: all(v.session.status.speed == 2.0 for v in views), "speed = 2 everywhere")
    frames = sum(c.frames for c in clients)
    for c in clients:
        c.close()
    wait_until(lambda: not pg.views, "every session to close")
    wait_until(lambda: sim_threads(pg) == 0, "every session's thread to end")
    assert len(pg.scheduler) == 0, "the scheduler still runs a closed session's turns"
    views.clear()
    return {"min_sim_seconds": min(advanced), "frames": frames}


def test_twenty_tabs_for_twenty_seconds() -> None:
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        first = run_round(pg, DURATION)
        wait_until(all_sessions_freed, "every Session object to be freed", 30.0)
        after_first = rss_mb()
        run_round(pg, 10.0)
        wait_until(all_sessions_freed, "every Session object to be freed", 30.0)
        after_second = rss_mb()
        print(
            f"\nload: {TABS} tabs x {DURATION:.0f} s; slowest sim advanced "
            f"{first['min_sim_seconds']:.1f} s; {first['frames']} frames sent; RSS "
            f"{after_first:.0f} MB after round 1, {after_second:.0f} MB after round 2"
        )
        assert after_second - after_first < 40.0, "memory grew after the sessions closed"
    finally:
        pg.close()
