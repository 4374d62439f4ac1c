"""Classroom load: N concurrent tabs on one playground server, bounded in time.

    python benchmarks/classroom_load.py [--tabs 20 40 60 100] [--shared] [--seconds 10]

For each N it starts a Playground on paper-social (port 0), opens N headless tabs of viser's
protocol in a separate process (``devtools/load_clients.py``: each sends a camera
and counts the frames that move the UAV bodies), lets them settle, then measures for
``--seconds``. It prints per N: the min and median scene updates/s per tab, every
simulation's real-time factor (min / median / max, sim seconds per wall second over the
window), the server's CPU (percent of one core) split by thread group, its resident memory
and the memory per extra session, and how many tabs were refused as over capacity.
Each N takes about settle + seconds + 10 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _devtools  # noqa: F401  (devtools/ on sys.path)
import hook_timer
import load_clients
import thread_cpu
from stack_sampler import StackSampler

from formation_playground import load_preset
from formation_playground.app.server.playground import MAX_SESSIONS, Playground
from formation_playground.app.server.workers import WorkerPool


def wait_for_curve(pg: Playground, timeout: float = 90.0) -> float:
    """The trade-off curve's 30 runs start with the server; measure after them."""
    start = time.monotonic()
    while not pg.tradeoff.curve_known(pg.scenario) and time.monotonic() - start < timeout:
        time.sleep(0.2)
    return time.monotonic() - start


def one_round(
    tabs: int, shared: bool, seconds: float, settle: float, cap: int | None, profile: bool
) -> dict:
    kwargs = {} if cap is None else {"max_sessions": cap}
    pg = Playground(load_preset("paper-social"), port=0, shared=shared, **kwargs)
    try:
        wait_for_curve(pg)
        time.sleep(1.0)
        rss0 = thread_cpu.rss_mb()
        clients = load_clients.spawn(pg.url, tabs, seconds, settle)
        time.sleep(settle)
        named = {pg.server._websock_server._server_thread: "viser event loop"}
        cpu0, groups0, wall0 = (
            thread_cpu.process_seconds(),
            thread_cpu.by_group(named),
            time.monotonic(),
        )
        live = pg.sessions()
        t0 = {id(s): s.sim_time for s in live}
        spent = dict.fromkeys(hook_timer.PARTS, 0.0)
        if profile:
            for s in live:
                hook_timer.instrument(s, spent)
            with StackSampler(named) as sampler:
                time.sleep(seconds)
            print(sampler.report(), flush=True)
        else:
            time.sleep(seconds)
        wall = time.monotonic() - wall0
        cpu = (thread_cpu.process_seconds() - cpu0) / wall
        groups1 = thread_cpu.by_group(named)
        rtf = [(s.sim_time - t0[id(s)]) / wall for s in live if id(s) in t0]
        frame_hz = pg.governor.frame_hz
        rss1 = thread_cpu.rss_mb()
        load = thread_cpu.load_average()
        counts = load_clients.counts_of(clients, timeout=seconds + settle + 120)
    finally:
        pg.close()
    return {
        **_tab_figures(tabs, counts, seconds),
        "rtf": sorted(rtf),
        "cpu_percent": 100 * cpu,
        "groups": {k: 100 * (groups1.get(k, 0.0) - groups0.get(k, 0.0)) / wall for k in groups1},
        "rss_mb": rss1,
        "mb_per_session": (rss1 - rss0) / max(1, len(live) if not shared else tabs),
        "load": load,
        "frame_hz": frame_hz,
        "spent_ms": {k: 1e3 * v / wall for k, v in spent.items()},
    }


def _tab_figures(tabs: int, counts: list[dict], seconds: float) -> dict:
    """What the clients counted: tabs served, told busy, failed; their update rates."""
    # A tab is served once it shows the loading note (its session is being built) or, in
    # --shared mode, moving bodies; told busy once it shows the busy note; a tab with neither
    # had no answer within settle + seconds.
    # (--shared refuses a busy tab's WebSocket with HTTP 503 instead: see server.py)
    busy = [c for c in counts if c["first_text"].startswith("**server busy")
            or "HTTP 503" in (c["refused"] or "")]  # fmt: skip
    served = [c for c in counts if c not in busy and
              ("loading the simulation" in c["first_text"] or c["scene_updates"] > 0)]  # fmt: skip
    failed = [c for c in counts if c["refused"] and c not in served and c not in busy]
    rates = [c["scene_updates_per_s"] for c in served] or [0.0]
    return {
        "tabs": tabs,
        "served": len(served),
        "busy": len(busy),
        "failed": len(failed),
        "unanswered": len(counts) - len(served) - len(busy) - len(failed),
        "rate_min": min(rates),
        "rate_median": statistics.median(rates),
        "kb_per_s_median": statistics.median([c["bytes"] / seconds / 1e3 for c in served] or [0]),
    }


def status_of(url: str) -> list[dict]:
    """Every worker's /_status.json, through the front."""
    with urllib.request.urlopen(url.rstrip("/") + "/_status.json", timeout=10) as response:
        return json.loads(response.read())["workers"]


def one_round_workers(tabs: int, workers: int, seconds: float, settle: float, cap: int | None
                      ) -> dict:  # fmt: skip
    """As one_round, with the sessions in ``workers`` processes behind a front (serve
    --workers): CPU and memory are the workers' and the front's, the clocks come from the
    status page."""
    pool = WorkerPool(
        load_preset("paper-social"), workers, host="127.0.0.1", port=0, token=None, dt=0.02,
        compare=False, max_sessions=cap or MAX_SESSIONS, say=lambda line: None,
    )  # fmt: skip
    try:
        pool.start()
        url = f"http://127.0.0.1:{pool.front.port}"
        pids = [p.pid for p in pool._processes.values()]
        time.sleep(2.0)  # the trade-off curves
        rss0 = sum(thread_cpu.rss_mb(pid) for pid in pids)
        clients = load_clients.spawn(url, tabs, seconds, settle)
        time.sleep(settle)
        front = {pool.front._thread: "front"}
        cpu0 = [thread_cpu.process_seconds_of(pid) for pid in pids]
        front0, wall0 = thread_cpu.by_group(front).get("front", 0.0), time.monotonic()
        t0 = load_clients.simulation_clocks(url)
        time.sleep(seconds)
        t1 = load_clients.simulation_clocks(url)
        wall = time.monotonic() - wall0
        split = pool.front.tabs()
        per_worker = [(thread_cpu.process_seconds_of(pid) - c) / wall
                      for pid, c in zip(pids, cpu0, strict=True)]  # fmt: skip
        front_cpu = (thread_cpu.by_group(front).get("front", 0.0) - front0) / wall
        rtf = [(t1[k] - t0[k]) / wall for k in t1 if k in t0]
        frame_hz = [w["frame_hz"] for w in status_of(url)]
        rss1 = sum(thread_cpu.rss_mb(pid) for pid in pids)
        load = thread_cpu.load_average()
        counts = load_clients.counts_of(clients, timeout=seconds + settle + 120)
    finally:
        pool.close()
    groups = {f"worker {k + 1}": 100 * c for k, c in enumerate(per_worker)}
    groups["front"] = 100 * front_cpu
    return {
        **_tab_figures(tabs, counts, seconds),
        "rtf": sorted(rtf),
        "cpu_percent": sum(groups.values()),
        "groups": groups,
        "rss_mb": rss1,
        "mb_per_session": (rss1 - rss0) / max(1, len(t1)),
        "load": load,
        "frame_hz": min(frame_hz),
        "spent_ms": {},
        "split": split,
    }


def report(r: dict) -> None:
    rtf = r["rtf"] or [0.0]
    print(
        f"{r['tabs']:4d} tabs: served {r['served']}, told busy {r['busy']}, failed "
        f"{r['failed']}, no answer yet {r['unanswered']}; "
        f"scene updates/s per tab min {r['rate_min']:.1f} / median {r['rate_median']:.1f} "
        f"({r['kb_per_s_median']:.0f} kB/s); real-time factor of {len(r['rtf'])} simulations "
        f"min {min(rtf):.3f} / median {statistics.median(rtf):.3f} / max {max(rtf):.3f}",
        flush=True,
    )
    groups = ", ".join(
        f"{k} {v:.0f}%" for k, v in sorted(r["groups"].items(), key=lambda kv: -kv[1]) if v >= 0.5
    )
    print(
        f"      server CPU {r['cpu_percent']:.0f}% of one core ({groups}); "
        f"RSS {r['rss_mb']:.0f} MB, "
        f"{r['mb_per_session']:.1f} MB per extra session; governor at {r['frame_hz']:.1f} "
        f"frames/s; load average {r['load']}",
        flush=True,
    )
    if "split" in r:
        print(f"      tabs per worker: {r['split']}")
    if any(r["spent_ms"].values()):
        parts = ", ".join(f"{k} {v:.0f}" for k, v in r["spent_ms"].items())
        print(f"      session threads, ms per wall second summed over sessions: {parts}")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--tabs", type=int, nargs="+", default=[20, 40, 60, 100])
    p.add_argument("--shared", action="store_true", help="projector mode (serve --shared)")
    p.add_argument("--seconds", type=float, default=10.0, help="measured window per N (s)")
    p.add_argument("--settle", type=float, default=8.0, help="after the connects (s)")
    p.add_argument("--cap", type=int, default=None, help="session cap (default: the server's)")
    p.add_argument("--profile", action="store_true", help="print where the server's time goes")
    p.add_argument("--workers", type=int, default=1, help="server processes (serve --workers)")
    args = p.parse_args()
    if args.workers > 1 and (args.shared or args.profile):
        p.error("--workers: not with --shared or --profile")
    mode = "shared (projector)" if args.shared else "one session per tab"
    if args.workers > 1:
        mode += f", {args.workers} worker processes behind a front"
    print(f"classroom load, paper-social, {mode}; {args.seconds:g} s measured per N "
          f"after {args.settle:g} s; load average {thread_cpu.load_average()}")  # fmt: skip
    for tabs in args.tabs:
        if args.workers > 1:
            report(one_round_workers(tabs, args.workers, args.seconds, args.settle, args.cap))
        else:
            report(one_round(tabs, args.shared, args.seconds, args.settle, args.cap, args.profile))


if __name__ == "__main__":
    main()
