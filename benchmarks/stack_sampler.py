"""A sampling profiler for every thread of this process (no dependencies): where the time goes.

Every ``interval`` s it looks at each thread's current Python stack and counts, per thread
group (see thread_cpu.group_of), the innermost frame that is in the project (``app/`` or the
core) and the innermost frame overall. Waiting frames (a thread parked in a wait, select or
sleep) are counted apart, so the shares are of busy samples. Sampling takes the GIL, so it
slows the server a little: use it to rank costs, not to time them.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter

import thread_cpu

IDLE = ("wait", "select", "sleep", "_worker", "get", "acquire", "poll", "run_forever",
        "_run_once", "recv", "accept")  # fmt: skip


def _label(frame) -> tuple[str, str]:
    leaf = f"{frame.f_code.co_filename.rsplit('/', 1)[-1]}:{frame.f_code.co_name}"
    f = frame
    while f is not None:
        name = f.f_code.co_filename
        if "formation_playground" in name or "/app/" in name:
            return f"{name.rsplit('/', 1)[-1]}:{f.f_code.co_name}", leaf
        f = f.f_back
    return "(outside the project)", leaf


class StackSampler:
    def __init__(self, named: dict[threading.Thread, str] | None = None, interval: float = 0.005):
        self.named = named or {}
        self.interval = interval
        self.project: Counter[tuple[str, str]] = Counter()
        self.leaves: Counter[tuple[str, str]] = Counter()
        self.busy = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stack-sampler", daemon=True)

    def __enter__(self) -> StackSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        me = threading.get_ident()
        while not self._stop.is_set():
            threads = {t.ident: t for t in threading.enumerate()}
            for ident, frame in sys._current_frames().items():
                if ident == me or frame.f_code.co_name in IDLE:
                    continue
                t = threads.get(ident)
                group = self.named.get(t) if t is not None else None
                group = group or thread_cpu.group_of(t.name if t else "?")
                project, leaf = _label(frame)
                self.project[(group, project)] += 1
                self.leaves[(group, leaf)] += 1
                self.busy += 1
            time.sleep(self.interval)

    def report(self, top: int = 15) -> str:
        total = max(1, self.busy)
        lines = ["  busy samples by thread group and innermost project frame:"]
        for (group, where), k in self.project.most_common(top):
            lines.append(f"    {100 * k / total:5.1f}%  {group:22s} {where}")
        lines.append("  ... and by innermost frame:")
        for (group, where), k in self.leaves.most_common(top):
            lines.append(f"    {100 * k / total:5.1f}%  {group:22s} {where}")
        return "\n".join(lines)
