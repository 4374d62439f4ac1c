"""The live trade-off curve: social measure against formation and tracking times over
α = β in [0.1, 10], computed in the background by the study code (no second sweep).

For the current scenario and graph the worker builds the points of a sweep grid
(``Grid(alpha_beta=...)`` and :func:`study.grid.point_scenario`) and runs each through
:func:`study.outcome.simulate_row`, exactly as ``formation-playground sweep`` does, one point
after the other in a daemon thread. A request with the same scenario up to the gains
is ignored; a newer request abandons the running one between two points. The dots (each
fleet's current setting) are separate, single runs, so a slider move costs one run (~30 ms).
"""

from __future__ import annotations

import copy
import json
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from formation_playground import Scenario
from formation_playground.study.grid import Grid, point_scenario
from formation_playground.study.outcome import simulate_row

#: α = β values of the curve: log-spaced over [0.1, 10].
GAINS = tuple(float(g) for g in np.geomspace(0.1, 10.0, 30))
#: Wall-time limit of one run (s): a stalled run becomes a recorded failure.
RUN_TIMEOUT = 20.0


@dataclass(frozen=True)
class Point:
    alpha: float  # mean α over the UAVs
    beta: float
    status: str  # "ok", "diverged" or "timeout"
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


def run_point(scenario: Scenario) -> Point:
    return point_of(scenario, simulate_row(scenario, RUN_TIMEOUT))


class TradeoffWorker:
    """Computes curves and dots off the sim thread; reports through the two callbacks."""

    def __init__(
        self,
        on_curve: Callable[[Curve], None],
        on_dots: Callable[[tuple[Point | None, ...]], None],
        fleets: int = 1,
        gains: Sequence[float] = GAINS,
        name: str = "tradeoff",
    ) -> None:
        self.on_curve, self.on_dots = on_curve, on_dots
        self.gains = tuple(gains)
        self._cond = threading.Condition()
        self._curve_request: Scenario | None = None
        self._dot_requests: dict[int, Scenario] = {}
        self._key: str | None = None
        self._stop = False
        self.dots: list[Point | None] = [None] * fleets
        self.curve: Curve | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def request(self, fleet: int, scenario: Scenario) -> None:
        """The fleet's settings changed: recompute its dot, and the curve if the scenario
        changed beyond the gains."""
        with self._cond:
            self._dot_requests[fleet] = scenario
            key = curve_key(scenario)
            if key != self._key:
                self._key = key
                self._curve_request = scenario
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()

    def _superseded(self, key: str) -> bool:
        with self._cond:
            return self._stop or self._key != key

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stop and self._curve_request is None and not self._dot_requests:
                    self._cond.wait()
                if self._stop:
                    return
                dots, self._dot_requests = self._dot_requests, {}
                curve_base, self._curve_request = self._curve_request, None
            try:
                if dots:  # the dots first: they answer a slider at once
                    for fleet, scenario in dots.items():
                        if fleet < len(self.dots):
                            self.dots[fleet] = run_point(scenario)
                    self._report(self.on_dots, tuple(self.dots))
                if curve_base is not None:
                    curve = self._curve(curve_base)
                    if curve is not None:
                        self.curve = curve
                        self._report(self.on_curve, curve)
            except Exception as exc:  # a failed curve is reported, never kills the worker
                print(f"formation-playground: trade-off curve failed: {exc!r}")

    def _curve(self, base: Scenario) -> Curve | None:
        key = curve_key(base)
        start = time.perf_counter()
        grid = Grid(alpha_beta=list(self.gains))
        points = []
        for point in grid.points():
            if self._superseded(key):
                return None
            with self._cond:  # a dot request waiting? answer it between two curve points
                dots, self._dot_requests = self._dot_requests, {}
            for fleet, scenario in dots.items():
                if fleet < len(self.dots):
                    self.dots[fleet] = run_point(scenario)
            if dots:
                self._report(self.on_dots, tuple(self.dots))
            points.append(run_point(point_scenario(base, grid, point)))
        return Curve(key, tuple(points), base.duration, time.perf_counter() - start)

    @staticmethod
    def _report(callback: Callable, value: object) -> None:
        try:
            callback(copy.copy(value))
        except Exception as exc:
            print(f"formation-playground: trade-off listener failed: {exc!r}")
