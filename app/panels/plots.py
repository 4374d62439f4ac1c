"""Live uPlot charts over the sliding window of one or more :class:`~.history.PlotHistory`.

One fleet: one line per UAV (max and mean above 10 UAVs). Compare mode: the fleets overlaid
in their colours (formation disagreement and ‖p_e,1‖ of each; min thrust and ε floor of each;
largest attitude error of each).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np
import viser

from .. import viser_adapter
from ..scene.scene import colors
from ..session.fleets import FleetSpec
from ..session.history import PlotHistory, per_uav_series

PLACEHOLDER_T = np.array([0.0, 1e-3])
#: Room above the top tick so its label is not cut off (px: top, right, bottom, left).
PADDING = (14, 24, 0, 0)
#: uPlot's default tick labels keep 3 decimals; a chart whose largest value is below
#: READABLE is shown in a smaller unit (mm, µm; 10⁻³ deg, ...) so its ticks stay distinct.
READABLE = 0.05
PREFIXES = ((1.0, ""), (1e3, "m"), (1e6, "µ"), (1e9, "n"))


#: A chart is a few hundred pixels wide: more samples than this per series are thinned out
#: before sending (a 120 s window has 2400; every tab gets every chart several times a second).
MAX_POINTS = 400


def thinned(length: int) -> np.ndarray:
    """Indices of at most MAX_POINTS evenly strided samples of ``length``, the last included."""
    if length <= MAX_POINTS:
        return np.arange(length)
    stride = -(-length // (MAX_POINTS - 1))
    return np.unique(np.r_[np.arange(0, length, stride), length - 1])


def _hex(rgb: Sequence[int] | np.ndarray) -> str:
    return "#" + "".join(f"{int(c):02x}" for c in rgb)


@dataclass(frozen=True)
class Unit:
    factor: float  # multiply values by this before plotting
    label: str  # e.g. "m", "mm", "µm", "10⁻³ deg"


def readable_unit(values: Sequence[np.ndarray], base: str) -> Unit:
    """The largest unit in which the biggest finite |value| is at least READABLE (metric
    prefixes for metres, powers of ten otherwise), so ticks never all read "0"."""
    peak = 0.0
    for v in values:
        v = np.asarray(v, dtype=float)
        finite = v[np.isfinite(v)]
        if len(finite):
            peak = max(peak, float(np.max(np.abs(finite))))
    for factor, prefix in PREFIXES:
        if peak * factor >= READABLE or factor == PREFIXES[-1][0]:
            if factor == 1.0:
                return Unit(1.0, base)
            if base == "m":
                return Unit(factor, f"{prefix}m")
            exponent = round(np.log10(factor))
            return Unit(factor, f"10⁻{_superscript(exponent)} {base}")
    return Unit(1.0, base)  # unreachable: the last prefix always matches


def _superscript(k: int) -> str:
    return str(k).translate(str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹"))


def epsilon_floor(epsilon: np.ndarray) -> tuple[float, str]:
    """The thrust floor line: min ε_i (Proposition 15) and its legend. Without a finite floor
    (an unbounded, linear σ gives ε = −∞) the line is drawn at 0 N and says so: a NaN or
    infinite value would blank the whole chart in viser's uPlot."""
    eps = float(np.min(epsilon)) if len(epsilon) else -np.inf
    if np.isfinite(eps):
        return eps, "ε floor (min ε_i)"
    return 0.0, "no ε floor (σ unbounded): 0 N shown"


class PlotPanel:
    """Three charts: formation/tracking errors, thrust with the ε floor, attitude error.

    The charts are made once; a new UAV count or ε floor replaces their series and data in
    one atomic message group (the client merges the updates of one batch). Removing and
    re-adding charts made viser's client log "Tried to update non-existent component": it
    applies removals before the updates of a batch.
    """

    TITLES = (
        ("Formation / tracking error", "m"),
        ("Thrust f_i", "N"),
        ("Attitude error angle of R̃", "deg"),
    )

    def __init__(
        self,
        gui: viser.GuiApi,
        n: int,
        folder: object | None = None,
        fleets: Sequence[FleetSpec] = (),
        atomic: Callable[[], AbstractContextManager[None]] | None = None,
    ) -> None:
        self.gui = gui
        self.atomic = atomic or contextlib.nullcontext
        self.folder = folder
        self.fleets = tuple(fleets) if len(fleets) > 1 else ()
        self.n = n
        self.epsilon = [np.zeros(n) for _ in range(max(1, len(self.fleets)))]
        self.units = ["m", "N", "deg"]
        self.layout = self._chart_series()
        empty = np.zeros(2)
        # Measured with viser 1.1.1: a uPlot created with empty arrays never draws later
        # updates, so each chart starts with two placeholder samples.
        common = {"aspect": 1.6, "scales": {"x": {"time": False}}, "padding": PADDING}
        with self.folder if self.folder is not None else contextlib.nullcontext():  # type: ignore[attr-defined]
            self.handles: list[viser.GuiUplotHandle] = [
                self.gui.add_uplot(
                    (PLACEHOLDER_T, *[empty] * (len(series) - 1)),
                    series,
                    title=self._title(i),
                    **common,
                )
                for i, series in enumerate(self.layout)
            ]

    @property
    def compare(self) -> bool:
        return bool(self.fleets)

    def _floor_labels(self) -> tuple[str, ...]:
        return tuple(epsilon_floor(e)[1] for e in self.epsilon)

    def _chart_series(self) -> list[tuple[dict, ...]]:
        floors = self._floor_labels()
        t = {"label": "t (s)"}
        if self.compare:
            err, thr, ang = [t], [t], [t]
            for k, f in enumerate(self.fleets):
                c = _hex(f.color)
                short = f.title.split(":")[0]
                err += [
                    {"label": f"{short}: max‖p_e,i − p_e,j‖", "stroke": c, "width": 2.5},
                    {"label": f"{short}: ‖p_e,1‖", "stroke": c, "width": 1.5, "dash": [6, 4]},
                ]
                thr += [
                    {"label": f"{short}: min f_i", "stroke": c, "width": 2},
                    {"label": f"{short}: {floors[k]}", "stroke": c, "width": 1, "dash": [3, 3]},
                ]
                ang += [{"label": f"{short}: max ∠R̃_i", "stroke": c, "width": 2}]
            return [tuple(err), tuple(thr), tuple(ang)]
        names, _ = per_uav_series(np.zeros((1, self.n)), self.n)
        palette = colors(len(names))

        def per(prefix: str) -> list[dict]:
            return [
                {"label": f"{prefix} {name}", "stroke": _hex(palette[i]), "width": 1.5}
                for i, name in enumerate(names)
            ]

        return [
            (t, {"label": "max‖p_e,i − p_e,j‖", "stroke": "#000000", "width": 2.5},
             *per("‖p_e‖")),
            (t, {"label": floors[0], "stroke": "#d62728", "width": 2, "dash": [6, 4]},
             *per("f")),
            (t, *per("∠R̃")),
        ]  # fmt: skip

    def _title(self, index: int) -> str:
        return f"{self.TITLES[index][0]} ({self.units[index]})"

    def _relayout(self) -> None:
        """New series (and matching placeholder data) in one message group, when needed."""
        layout = self._chart_series()
        if layout == self.layout:
            return
        self.layout = layout
        with self.atomic():
            for i, (handle, series) in enumerate(zip(self.handles, layout, strict=True)):
                viser_adapter.assign(handle, "data", self._fill(i, PLACEHOLDER_T, []))
                handle.series = series

    def set_epsilon(self, epsilon: np.ndarray, fleet: int = 0) -> None:
        self.epsilon[fleet] = np.asarray(epsilon, dtype=float)

    def _set_unit(self, index: int, unit: Unit) -> None:
        if self.units[index] != unit.label:
            self.units[index] = unit.label
            self.handles[index].title = self._title(index)

    def _fill(self, index: int, t: np.ndarray, columns: list) -> tuple[np.ndarray, ...]:
        """``columns`` fitted to the chart's series count (zeros where missing), thinned to at
        most MAX_POINTS samples (the latest always kept). Float64: viser's client reads uPlot
        data as such."""
        count = len(self.layout[index]) - 1
        keep = thinned(len(t))
        zeros = np.zeros(len(keep))
        cols = [np.asarray(c, dtype=float)[keep] for c in columns[:count]]
        return (np.asarray(t, dtype=float)[keep], *cols, *[zeros] * (count - len(cols)))

    def update(self, histories: Sequence[PlotHistory] | PlotHistory) -> None:
        # One message group: the three charts go out together, with one wake-up of the loop.
        with self.atomic():
            self._update(histories)

    def _update(self, histories: Sequence[PlotHistory] | PlotHistory) -> None:
        if isinstance(histories, PlotHistory):
            histories = (histories,)
        self.n = histories[0].n
        self._relayout()
        length = min(len(h.t) for h in histories)
        if length < 2:  # a reset: show an empty window, not the old run
            for i, h in enumerate(self.handles):
                viser_adapter.assign(h, "data", self._fill(i, PLACEHOLDER_T, []))
            return
        t = histories[0].t[-length:]
        if self.compare:
            errors, thrust, angle = self._compare_series(histories, length)
        else:
            errors, thrust, angle = self._single_series(histories[0])
        for chart, group, base in ((0, errors, "m"), (2, angle, "deg")):
            unit = readable_unit(group, base)
            self._set_unit(chart, unit)
            series = self._fill(chart, t, [np.asarray(v) * unit.factor for v in group])
            viser_adapter.assign(self.handles[chart], "data", series)
        viser_adapter.assign(self.handles[1], "data", self._fill(1, t, thrust))

    def _single_series(self, h: PlotHistory) -> tuple[list, list, list]:
        _, tracking = per_uav_series(h.tracking, h.n)
        _, thrust = per_uav_series(h.thrust, h.n)
        _, angle = per_uav_series(h.attitude_angle, h.n)
        floor = np.full(len(h.t), epsilon_floor(self.epsilon[0])[0])
        return [h.disagreement, *tracking], [floor, *thrust], list(angle)

    def _compare_series(
        self, histories: Sequence[PlotHistory], length: int
    ) -> tuple[list, list, list]:
        errors, thrust, angle = [], [], []
        for k, h in enumerate(histories):
            errors += [h.disagreement[-length:], h.tracking[-length:, 0]]
            floor = np.full(length, epsilon_floor(self.epsilon[k])[0])
            thrust += [h.thrust[-length:].min(axis=1), floor]
            angle.append(h.attitude_angle[-length:].max(axis=1))
        return errors, thrust, angle
