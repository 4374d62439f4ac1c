"""CPU time of this process by thread (Linux /proc), grouped by what the thread does.

Used by the load benchmarks to say where the server's time goes: the simulation threads
(stepping, snapshots and the scene/plot calls they make), viser's event loop (serialising,
compressing and sending every tab's messages), viser's callback pool, validation workers,
the trade-off service, and the rest.
"""

from __future__ import annotations

import os
import threading
from collections import defaultdict

TICKS = os.sysconf("SC_CLK_TCK")


def _stat_seconds(path: str) -> float:
    """utime + stime (s) of a /proc .../stat file; 0 once the thread or process is gone."""
    try:
        with open(path) as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICKS


def _thread_seconds(tid: int) -> float:
    return _stat_seconds(f"/proc/self/task/{tid}/stat")


def group_of(name: str) -> str:
    if name.endswith("-sim"):  # a session of its own, or the playground's sessions-sim
        return "simulation threads"
    if "-worker" in name:
        return "validation workers"
    if name.startswith("tradeoff"):
        return "trade-off service"
    if name.startswith("ThreadPoolExecutor"):
        return "viser callback pool"
    if name == "MainThread":
        return "main thread"
    return "other"


def by_group(named: dict[threading.Thread, str] | None = None) -> dict[str, float]:
    """CPU seconds used so far by the live threads, per group (``named``: groups of threads
    whose names say nothing, such as viser's event loop thread)."""
    named = named or {}
    out: dict[str, float] = defaultdict(float)
    for t in threading.enumerate():
        if t.native_id is not None:
            out[named.get(t) or group_of(t.name)] += _thread_seconds(t.native_id)
    return dict(out)


def process_seconds() -> float:
    """CPU seconds of the whole process (user + system), threads that ended included."""
    times = os.times()
    return times.user + times.system


def process_seconds_of(pid: int) -> float:
    """CPU seconds (user + system) of another process so far; 0 once it is gone."""
    return _stat_seconds(f"/proc/{pid}/stat")


def rss_mb(pid: int | str = "self") -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def load_average() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])
