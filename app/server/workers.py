"""``serve --workers N``: N playground servers in processes of their own, behind one front.

Each worker is a whole playground server (server.Playground) on a loopback port, started with
``python -m formation_playground.app.server.workers`` and told its settings as one JSON line on its
standard input; it answers with :data:`READY` and its port, then serves until its standard
input closes (the parent stopped, or died). The parent (:class:`WorkerPool`) puts a front
(front.py) on the address the tabs open, adds each worker to it once it is ready, passes the
workers' own lines on with their names, and takes a worker that stops out of the front and
starts it again (at most :data:`MAX_RESTARTS` times).

The first worker starts alone: it compiles the maths into numba's cache on a first start (or
loads it), so the others load it instead of compiling it again side by side.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from math import ceil

from formation_playground import Scenario

from .front import Front

#: What a worker prints, with its port, once it serves.
READY = "worker serving on port"
#: What a worker prints when numba's cache lacks the maths (a first start) and it compiles them.
COMPILING = "compiling the maths into numba's cache (a first start: a minute or two)"
#: How long a worker may take to start (a first start compiles the maths: about two minutes on
#: a slow 2-core machine), s.
START_TIMEOUT = 600.0
#: How long a worker may take to stop once asked, s (then it is killed).
STOP_TIMEOUT = 10.0
#: A worker that stops on its own is started again, at most this many times.
MAX_RESTARTS = 3


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker serves (the pool gives each one its name)."""

    scenario: Scenario
    host: str  # the address the tabs open (the front's)
    front_port: int
    token: str | None
    dt: float
    compare: bool | str
    max_sessions: int  # this worker's share of the cap
    allow_no_origin: bool = False

    def line(self, name: str) -> str:
        return json.dumps({
            "name": name, "scenario": self.scenario.to_json(), "host": self.host,
            "front_port": self.front_port, "token": self.token, "dt": self.dt,
            "compare": self.compare, "max_sessions": self.max_sessions,
            "allow_no_origin": self.allow_no_origin,
        })  # fmt: skip


class WorkerPool:
    """The front on ``host:port`` and ``count`` workers behind it (:meth:`start`)."""

    def __init__(
        self,
        scenario: Scenario,
        count: int,
        *,
        host: str,
        port: int,
        token: str | None,
        dt: float,
        compare: bool | str,
        max_sessions: int,
        allow_no_origin: bool = False,
        say: Callable[[str], None] = print,
    ) -> None:
        if count < 1:
            raise ValueError(f"count = {count}: at least one worker")
        self.count, self.say = count, say
        self.front = Front(host, port)
        self.settings = WorkerSettings(
            scenario,
            host,
            self.front.port,
            token,
            dt,
            compare,
            ceil(max_sessions / count),
            allow_no_origin,
        )
        self._processes: dict[str, subprocess.Popen] = {}
        self._lock = threading.Lock()
        self._closing = False
        self._restarts: dict[str, int] = {}  # worker -> times it stopped on its own
        #: Set when no worker is left (each one stopped on its own).
        self.all_stopped = threading.Event()

    def start(self) -> None:
        """Start the workers (the first alone, then the others at once) and wait until each
        one serves; RuntimeError if one does not."""
        try:
            self._start(["worker1"])
            self._start([f"worker{k}" for k in range(2, self.count + 1)])
        except BaseException:
            self.close()
            raise

    def _start(self, names: list[str]) -> None:
        ready = {name: threading.Event() for name in names}
        started: dict[str, subprocess.Popen] = {}
        for name in names:
            with self._lock:
                if self._closing:
                    raise RuntimeError(f"{name} not started: the workers are stopping")
            process = subprocess.Popen(
                [sys.executable, "-m", __name__], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                text=True, bufsize=1, start_new_session=True,  # Ctrl-C reaches the parent only
            )  # fmt: skip
            started[name] = process
            with self._lock:
                self._processes[name] = process
            assert process.stdin is not None
            process.stdin.write(self.settings.line(name) + "\n")
            process.stdin.flush()
            threading.Thread(
                target=self._watch, args=(name, process, ready[name]), daemon=True,
                name=f"{name}-lines",
            ).start()  # fmt: skip
        for name, event in ready.items():
            if not event.wait(START_TIMEOUT) or started[name].poll() is not None:
                raise RuntimeError(f"{name} did not start (see its lines above)")

    def _watch(self, name: str, process: subprocess.Popen, ready: threading.Event) -> None:
        """Pass the worker's lines on; add it to the front once it serves; take it out when
        it stops."""
        assert process.stdout is not None
        for line in process.stdout:
            text = line.rstrip("\n")
            if text.startswith(READY) and not ready.is_set():
                self.front.add(name, int(text.split()[-1]))
                ready.set()
            else:
                self.say(f"[{name}] {text}")
        code = process.wait()
        self.front.remove(name)
        ready.set()  # (a worker that stops before it serves: start() sees it has stopped)
        with self._lock:
            closing = self._closing
            self._processes.pop(name, None)
            left = len(self._processes)
        if closing:
            return
        with self._lock:
            self._restarts[name] = restarts = self._restarts.get(name, 0) + 1
        again = restarts <= MAX_RESTARTS
        self.say(
            f"warning: {name} stopped (exit code {code}); its tabs lost their simulation and "
            + (f"go to the other workers when they reconnect; starting {name} again"
               if again else f"it stopped {restarts} times: not starting it again")
        )  # fmt: skip
        if again:
            try:
                self._start([name])
                self.say(f"{name} serves again")
                return
            except RuntimeError as exc:
                self.say(f"warning: {exc}")
                return  # its own watcher has said so and counted it
        with self._lock:
            left = len(self._processes)
        if left == 0:
            self.all_stopped.set()

    def close(self) -> None:
        """Ask every worker to stop (its standard input closes), then stop the front."""
        with self._lock:
            self._closing = True
            processes = list(self._processes.values())
        for process in processes:
            try:
                if process.stdin is not None:
                    process.stdin.close()
            except OSError:
                pass
        for process in processes:
            try:
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        self.front.close()


def load_or_compile(say: Callable[[str], None]) -> bool:
    """Load the maths from numba's cache; where it lacks them (a first start), say so and
    compile them. True if it compiled."""
    from formation_playground.warm_up import load_cached, warm_up

    # The wait is announced only when there is one: a warm start loads in about a second.
    if load_cached():
        return False
    say(COMPILING)
    warm_up()
    return True


def worker_main() -> int:
    """A worker: read the settings line, serve, stop when standard input closes."""
    from .playground import Behind, Playground, freeze_long_lived_objects

    settings = json.loads(sys.stdin.readline())
    scenario = Scenario.from_json(settings["scenario"], source=settings["name"])
    load_or_compile(lambda line: print(line, flush=True))  # the parent passes it on, named
    playground = Playground(
        scenario, host=settings["host"], dt=settings["dt"], compare=settings["compare"],
        max_sessions=settings["max_sessions"], allow_no_origin=settings["allow_no_origin"],
        behind=Behind(settings["front_port"], settings["token"]),
    )  # fmt: skip
    freeze_long_lived_objects()
    try:
        print(f"{READY} {playground.server.get_port()}", flush=True)
        sys.stdin.read()  # until the parent closes it
    finally:
        playground.close()
    return 0


if __name__ == "__main__":
    code = worker_main()
    sys.stdout.flush()
    os._exit(code)  # not Python's shutdown: threads in compiled code would abort it
