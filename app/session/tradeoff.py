"""The live trade-off curve: social measure against formation and tracking times over
α = β in [0.1, 10], computed in the background by the study code (no second sweep).

For the current scenario and graph the worker builds the points of a sweep grid
(``Grid(alpha_beta=...)`` and :func:`study.grid.point_scenario`) and runs each through
:func:`study.outcome.simulate_row`, exactly as ``formation-playground sweep`` does, one point
after the other in a daemon thread. A request with the same scenario up to the gains
is ignored; a newer request abandons the running one between two points. The dots (each
fleet's current setting) are separate, single runs, so a slider move costs one run. A request
only hands the scenario over: its keys (the scenario serialised) are made on the service's
thread, never on the caller's (the simulation's, after a gain change).
"""

from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_playground import Certificate, Scenario, certify
from formation_playground.engine import execution
from formation_playground.scenario.scenario import reference_thrust_per_mass
from formation_playground.study.grid import Grid, point_scenario
from formation_playground.study.outcome import simulate_row

#: α = β values of the curve: log-spaced over [0.1, 10].
GAINS = tuple(float(g) for g in np.geomspace(0.1, 10.0, 30))
#: Wall-time limit of one run (s): a stalled run becomes a recorded failure.
RUN_TIMEOUT = 20.0
#: How long ``close`` waits for a run in progress (s): at most one run.
CLOSE_TIMEOUT = RUN_TIMEOUT
#: Curve points computed side by side (the machine this was built for has 2 cores).
WORKERS = 2
#: Largest fleet that gets a curve: its 30 runs of 1000 UAVs took over two minutes of both
#: cores here, taking them from the live simulation.
MAX_CURVE_UAVS = 50


def has_curve(scenario: Scenario) -> bool:
    return scenario.n <= MAX_CURVE_UAVS


@dataclass(frozen=True)
class Point:
    alpha: float  # mean α over the UAVs
    beta: float
    status: str  # "ok", "diverged", "timeout" or "failed" (refused by the run's budget)
    social: float | None  # mean departure from the own reference (m), see metrics.py
    formation_time: float | None  # s; None: never settles within the run
    tracking_time: float | None


@dataclass(frozen=True)
class Curve:
    key: str
    points: tuple[Point, ...]
    duration: float  # the run length of every point (s)
    seconds: float  # wall time the computation took


def curve_key(scenario: Scenario) -> str:
    """What the curve depends on: the scenario without its gains, name and description."""
    dump = scenario.model_dump(mode="json")
    for key in ("name", "description"):
        dump.pop(key, None)
    for u in dump["uavs"]:
        u.pop("alpha", None)
        u.pop("beta", None)
    return json.dumps(dump, sort_keys=True)


def point_of(scenario: Scenario, row: dict) -> Point:
    alphas = [u.alpha for u in scenario.uavs]
    betas = [u.beta for u in scenario.uavs]
    return Point(
        alpha=float(np.mean(alphas)),
        beta=float(np.mean(betas)),
        status=str(row["status"]),
        social=row.get("social"),
        formation_time=row.get("formation_time"),
        tracking_time=row.get("tracking_time"),
    )


def run_point(scenario: Scenario, certificate: Certificate | None = None) -> Point:
    """One run of ``scenario`` (``certificate``: its certificate if known: none is made)."""
    return point_of(scenario, simulate_row(scenario, RUN_TIMEOUT, certificate))


class TradeoffService:
    """One background thread per playground that computes curves and points, caching both.

    Every tab of a playground asks for the same curve (the same scenario up to the gains), so
    it is computed once; a point (a fleet's current setting) is cached by its scenario. The
    cache is the process's (a result depends only on its scenario): a second playground in a
    notebook or a test process, or a preset chosen again, gets its curve at once. Jobs
    are tagged with an ``owner`` (a tab's view): :meth:`cancel` drops an owner's pending
    callbacks, and a curve nobody waits for any more is abandoned between two points. Points
    go before curves: they answer a slider at once.
    """

    def __init__(self, gains: Sequence[float] = GAINS, name: str = "tradeoff") -> None:
        self.gains = tuple(gains)
        self._cond = threading.Condition()
        self._curve_jobs: OrderedDict[str, tuple[Scenario, list[_Callback]]] = OrderedDict()
        self._point_jobs: OrderedDict[str, tuple[Scenario, list[_Callback]]] = OrderedDict()
        self._deliveries: deque[tuple[object, Callable, object]] = deque()
        #: Requests not yet keyed: (kind, scenario, certificate, owner, callback).
        self._incoming: deque[tuple[str, Scenario, Certificate | None, object, Callable]] = deque()
        self._certificates: dict[str, Certificate] = {}  # known certificates of point jobs
        self._stop = False
        self.curves_computed = 0
        self._pool = ThreadPoolExecutor(WORKERS, thread_name_prefix=f"{name}-run")
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # ---- requests (any thread) -----------------------------------------------------------
    def request_curve(self, scenario: Scenario, owner: object, callback: Callable) -> None:
        """``callback(curve)`` once the curve of ``scenario`` (gains ignored) is known; this
        replaces the owner's earlier curve requests."""
        self._request("curve", scenario, None, owner, callback)

    def curve_known(self, scenario: Scenario) -> bool:
        """The curve of ``scenario`` (gains ignored) is computed (in this process)."""
        return _cached(_CURVES, (self.gains, curve_key(scenario))) is not None

    def request_point(
        self,
        scenario: Scenario,
        owner: object,
        callback: Callable,
        certificate: Certificate | None = None,
    ) -> None:
        """``callback(point)`` with the metrics of ``scenario`` itself (``certificate``: its
        certificate, if known); this replaces the owner's earlier point requests."""
        self._request("point", scenario, certificate, owner, callback)

    def _request(
        self,
        kind: str,
        scenario: Scenario,
        certificate: Certificate | None,
        owner: object,
        callback: Callable,
    ) -> None:
        with self._cond:
            self._incoming.append((kind, scenario, certificate, owner, callback))
            self._cond.notify()

    def _admit(self) -> None:
        """Key the requests that came in (on the service's thread, under its condition): an
        owner's newer request replaces its older ones; a cached result is delivered."""
        while self._incoming:
            kind, scenario, certificate, owner, callback = self._incoming.popleft()
            jobs, cache = (
                (self._curve_jobs, _CURVES) if kind == "curve" else (self._point_jobs, _POINTS)
            )
            key = curve_key(scenario) if kind == "curve" else scenario.model_dump_json()
            if any(cb[0] == owner for cb in jobs.get(key, (None, []))[1]):
                continue  # the owner waits for this very result already
            self._drop(jobs, owner)
            cached = _cached(cache, (self.gains, key) if kind == "curve" else key)
            if cached is not None:
                self._deliveries.append((owner, callback, cached))
                continue
            if certificate is not None:
                self._certificates[key] = certificate
            _, callbacks = jobs.setdefault(key, (scenario, []))
            callbacks.append((owner, callback))

    def cancel(self, owner: object) -> None:
        with self._cond:
            self._incoming = deque(r for r in self._incoming if r[3] != owner)
            self._drop(self._curve_jobs, owner)
            self._drop(self._point_jobs, owner)
            kept = [d for d in self._deliveries if d[0] != owner]
            self._deliveries.clear()
            self._deliveries.extend(kept)

    def close(self) -> None:
        """Stop, and wait for the thread to end (it stops between two runs). A process that
        exits while the thread still builds or validates a scenario aborts: Python ends a
        daemon thread at exit from inside pydantic-core's compiled code, which cannot unwind
        it ("FATAL: exception not rethrown", exit code 134)."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._pool.shutdown(wait=False, cancel_futures=True)
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=CLOSE_TIMEOUT)

    def _drop(self, jobs: OrderedDict, owner: object) -> None:
        """The owner's callbacks off ``jobs``; a job nobody waits for any more goes."""
        for key in list(jobs):
            _, callbacks = jobs[key]
            callbacks[:] = [cb for cb in callbacks if cb[0] != owner]
            if not callbacks:
                del jobs[key]
                self._certificates.pop(key, None)

    # ---- the thread ----------------------------------------------------------------------
    def _next(self) -> tuple[str, str, Any] | None:
        with self._cond:
            while True:
                self._admit()
                if self._stop or self._point_jobs or self._curve_jobs or self._deliveries:
                    break
                self._cond.wait()
            if self._stop:
                return None
            if self._deliveries:
                _, callback, value = self._deliveries.popleft()
                return "deliver", "", (callback, value)
            if self._point_jobs:
                key = next(iter(self._point_jobs))
                return "point", key, self._point_jobs[key][0]
            key = next(iter(self._curve_jobs))
            return "curve", key, self._curve_jobs[key][0]

    def _finish(
        self, jobs: OrderedDict, cache: OrderedDict, key: str, value: object, cached_as: Any = None
    ) -> None:
        _store(cache, key if cached_as is None else cached_as, value)
        with self._cond:
            _, callbacks = jobs.pop(key, (None, []))
        for _, callback in callbacks:
            _report(callback, value)

    def _run(self) -> None:
        while True:
            job = self._next()
            if job is None:
                return
            self._do(*job)
            # Drop the job before waiting for the next one: a finished job's callback must
            # not keep a closed tab's view (and its Session) alive while the thread waits.
            del job

    def _do(self, kind: str, key: str, scenario: Any) -> None:
        try:
            if kind == "deliver":
                _report(*scenario)
            elif kind == "point":
                self._point(key, scenario)
            else:
                curve = self._curve(key, scenario)
                if curve is not None:
                    self.curves_computed += 1
                    self._finish(self._curve_jobs, _CURVES, key, curve, (self.gains, key))
        except Exception as exc:  # a failed run is reported, never kills the thread
            if not self._stop:
                print(f"formation-playground: trade-off {kind} failed: {exc!r}")
            with self._cond:
                (self._point_jobs if kind == "point" else self._curve_jobs).pop(key, None)

    def _compiled_for(self, scenario: Scenario, jobs: OrderedDict, key: str) -> bool:
        """Wait until the whole runs ``scenario`` needs are compiled: False if the service
        stops or nobody wants the job any more meanwhile. On a first start, while numba
        compiles, a point as plain Python takes about 6 s of a core and a curve minutes, taken
        from the live simulations and from the compile itself. DOP853's whole runs with ideal
        links come second, the rest (RKMK4's, links other than ideal) last."""
        adaptive = scenario.communication is None and scenario.integrator.method == "dop853"
        needs = execution.ADAPTIVE_RUNS if adaptive else execution.Kernels._fields
        while not execution.wait_until_compiled(timeout=0.5, names=needs):
            with self._cond:
                if self._stop or key not in jobs:
                    return False
        return True

    def _point(self, key: str, scenario: Scenario) -> None:
        if self._compiled_for(scenario, self._point_jobs, key):
            with self._cond:
                certificate = self._certificates.pop(key, None)
            self._finish(self._point_jobs, _POINTS, key, run_point(scenario, certificate))

    def _curve(self, key: str, base: Scenario) -> Curve | None:
        if not self._compiled_for(base, self._curve_jobs, key):
            return None
        start = time.perf_counter()
        grid = Grid(alpha_beta=list(self.gains))
        scenarios = [point_scenario(base, grid, point) for point in grid.points()]
        capacity = reference_thrust_per_mass(base)[0]  # the gains do not change the reference
        certificates = [certify(s, capacity=capacity) for s in scenarios]
        points: list[Point] = []
        for first in range(0, len(scenarios), WORKERS):
            with self._cond:
                self._admit()
                if self._stop or key not in self._curve_jobs:
                    return None  # nobody waits for this curve any more
                waiting = next(iter(self._point_jobs.items()), None)
            if waiting is not None:  # answer a slider between two curve points
                point_key, (scenario, _) = waiting
                self._point(point_key, scenario)
            # The compiled kernel releases the GIL: WORKERS runs go side by side.
            batch = slice(first, first + WORKERS)
            points += self._pool.map(run_point, scenarios[batch], certificates[batch])
        return Curve(key, tuple(points), base.duration, time.perf_counter() - start)


_Callback = tuple[object, Callable]
#: Curves and points kept (a curve is ~30 runs: keep the recent scenarios of every tab).
CACHE_SIZE = 64
#: The process's results: curves by (gains, curve_key), points by scenario JSON.
_CURVES: OrderedDict[tuple, Curve] = OrderedDict()
_POINTS: OrderedDict[str, Point] = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _cached(cache: OrderedDict, key: object) -> Any:
    with _CACHE_LOCK:
        return cache.get(key)


def _store(cache: OrderedDict, key: object, value: object) -> None:
    with _CACHE_LOCK:
        cache[key] = value
        while len(cache) > CACHE_SIZE:
            cache.popitem(last=False)


def _report(callback: Callable, value: object) -> None:
    try:
        callback(value)
    except Exception as exc:
        print(f"formation-playground: trade-off listener failed: {exc!r}")


class FleetTradeoff:
    """One view's use of the service: the curve of its scenario and one dot per fleet."""

    def __init__(
        self,
        service: TradeoffService,
        fleets: int,
        on_curve: Callable[[Curve], None],
        on_dots: Callable[[tuple[Point | None, ...]], None],
        on_not_computed: Callable[[int], None] = lambda n: None,
    ) -> None:
        self.service, self.on_curve, self.on_dots = service, on_curve, on_dots
        self.on_not_computed = on_not_computed
        self.dots: list[Point | None] = [None] * fleets
        self.curve: Curve | None = None
        self._wanted: list[Scenario | None] = [None] * fleets
        self._lock = threading.Lock()

    def request(
        self, fleet: int, scenario: Scenario, certificate: Certificate | None = None
    ) -> None:
        """The fleet's settings changed: its dot, and the curve if the scenario changed
        beyond the gains (fleet 0's scenario defines the curve; the service decides)."""
        with self._lock:
            self._wanted[fleet] = scenario
        if not has_curve(scenario):
            self.dots[fleet] = None
            if fleet == 0:
                self.service.cancel(self)
                self.on_not_computed(scenario.n)
            return
        self.service.request_point(
            scenario, (self, fleet), lambda p, k=fleet, s=scenario: self._dot(k, s, p),
            certificate,
        )  # fmt: skip
        if fleet == 0:
            self.service.request_curve(scenario, self, self._curve)

    def _dot(self, fleet: int, scenario: Scenario, point: Point) -> None:
        with self._lock:
            if self._wanted[fleet] is not scenario:
                return  # a newer setting is on its way
            self.dots[fleet] = point
            dots = tuple(self.dots)
        self.on_dots(dots)

    def _curve(self, curve: Curve) -> None:
        if curve is self.curve:
            return  # the same curve again (the gains changed, not the rest)
        self.curve = curve
        self.on_curve(curve)

    def close(self) -> None:
        self.service.cancel(self)
        for fleet in range(len(self.dots)):
            self.service.cancel((self, fleet))
