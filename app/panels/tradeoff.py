"""The trade-off curve as a picture in the panel (matplotlib Agg, drawn off the sim thread).

x: the social measure (mean departure from the own reference, m); y: the formation time and
the tracking time (s). A setting whose time never settles within the run is drawn on the
top edge with an open marker ("never"). Each fleet's current setting is a large dot in its
colour, so moving a gain slider moves the dot along (or off) the curve.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Sequence

import numpy as np
import viser
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..session.fleets import FleetSpec
from ..session.tradeoff import MAX_CURVE_UAVS, Curve, Point

SIZE_PX = (560, 470)  # drawn at the panel's width or so, so that its text reads on a projector
DPI = 100
LABELLED_GAINS = (0.1, 1.0, 10.0)
FONT = 13


def _rgb(color: Sequence[int]) -> tuple[float, float, float]:
    return tuple(c / 255 for c in color)  # type: ignore[return-value]


def _times(points: Sequence[Point], field: str, ceiling: float) -> tuple[np.ndarray, np.ndarray]:
    values = [getattr(p, field) for p in points]
    never = np.array([v is None for v in values], dtype=bool)
    return np.array([ceiling if v is None else v for v in values], dtype=float), never


WAITING = "computing the curve…"


def render(
    curve: Curve | None,
    dots: Sequence[Point | None],
    fleets: Sequence[FleetSpec],
    note: str = WAITING,
) -> np.ndarray:
    """An RGB image (H, W, 3) of the curve and the dots (read-only: the same picture is
    shared by every tab that shows it, so a class of tabs draws it once, not once a tab)."""
    with _drawing:  # tabs connecting at once must not all draw the same picture
        return _render(curve, tuple(dots), tuple(fleets), note)


_drawing = threading.Lock()


@functools.lru_cache(maxsize=32)
def _render(
    curve: Curve | None, dots: tuple[Point | None, ...], fleets: tuple[FleetSpec, ...], note: str
) -> np.ndarray:
    image = _draw(curve, dots, fleets, note)
    image.flags.writeable = False
    return image


def _draw(
    curve: Curve | None, dots: Sequence[Point | None], fleets: Sequence[FleetSpec], note: str
) -> np.ndarray:
    fig = Figure(figsize=(SIZE_PX[0] / DPI, SIZE_PX[1] / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlabel("how far UAVs leave their own path (m)", fontsize=FONT)
    ax.set_ylabel("time to settle (s)", fontsize=FONT)
    ax.tick_params(labelsize=FONT - 2)
    ceiling = curve.duration if curve is not None else 30.0
    if curve is None:
        ax.text(0.5, 0.5, note, ha="center", va="center", fontsize=FONT + 2,
                transform=ax.transAxes)  # fmt: skip
    else:
        ok = [p for p in curve.points if p.status == "ok" and p.social is not None]
        ok.sort(key=lambda p: p.social)  # type: ignore[arg-type, return-value]
        x = np.array([p.social for p in ok], dtype=float)
        for field, style, name in (
            ("formation_time", "-", "● group closes up"),
            ("tracking_time", "--", "■ back on own paths"),
        ):
            y, never = _times(ok, field, ceiling)
            ax.plot(x, y, style, color="0.3", lw=2.2, label=name, zorder=2)
            if never.any():
                ax.plot(x[never], y[never], "^", mfc="white", color="0.3", ms=7, zorder=2)
        for g in LABELLED_GAINS:
            p = min(ok, key=lambda q: abs(np.log(q.alpha / g)), default=None)
            if p is not None and p.formation_time is not None:
                ax.annotate(f"α=β={g:g}", (p.social, p.formation_time), textcoords="offset points",
                            xytext=(-10, -18), fontsize=FONT - 2, color="0.35")  # fmt: skip
        ax.set_ylim(0, ceiling * 1.1)
        ax.axhline(ceiling, color="0.6", lw=0.8, ls=":")
        ax.text(0.02, ceiling, f"never (> {ceiling:g} s)", va="bottom", fontsize=FONT - 3,
                color="0.4", transform=ax.get_yaxis_transform())  # fmt: skip
    for spec, dot in zip(fleets, dots, strict=False):
        if dot is None or dot.social is None:
            continue
        c = _rgb(spec.color)
        for field, marker in (("formation_time", "o"), ("tracking_time", "s")):
            v = getattr(dot, field)
            ax.plot(dot.social, ceiling if v is None else v, marker, color=c, ms=14,
                    mec="black", mew=1.2, zorder=5)  # fmt: skip
        name = spec.title.split(":")[0] if spec.title else "now"
        label = f"{name}: α={dot.alpha:.2g}, β={dot.beta:.2g}"
        ax.plot([], [], "o", color=c, ms=11, mec="black", label=label)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=FONT - 3, loc="upper right", framealpha=0.9)
    ax.set_title("The trade-off: social costs time", fontsize=FONT + 1)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class TradeoffPanel:
    """The picture and a status line in the Trade-off folder; redrawn on every change."""

    def __init__(self, gui: viser.GuiApi, fleets: Sequence[FleetSpec], folder: object) -> None:
        self.fleets = tuple(fleets)
        self._lock = threading.Lock()
        self.curve: Curve | None = None
        self.dots: tuple[Point | None, ...] = (None,) * len(self.fleets)
        self.redraws = 0
        with folder:  # type: ignore[attr-defined]
            self.status = gui.add_markdown("computing the trade-off curve in the background…")
            self.image = gui.add_image(render(None, self.dots, self.fleets), format="png")

    def show_curve(self, curve: Curve) -> None:
        with self._lock:
            self.curve = curve
            self._redraw()
        ok = sum(p.status == "ok" for p in curve.points)
        self.status.content = (
            f"{len(curve.points)} settings of α = β in [0.1, 10] for this scenario and graph "
            f"({ok} ran to the end), computed in {curve.seconds:.1f} s by the same core."
        )

    def show_not_computed(self, n: int) -> None:
        """A fleet too large for the curve's 30 background runs (tradeoff.MAX_CURVE_UAVS)."""
        text = f"no curve for {n} UAVs (it is computed for up to {MAX_CURVE_UAVS})"
        with self._lock:
            self.curve, self.dots = None, (None,) * len(self.fleets)
            self.image.image = render(None, self.dots, self.fleets, text)
            self.redraws += 1
        self.status.content = (
            f"The trade-off curve takes 30 runs of the whole fleet: it is computed for fleets "
            f"of up to {MAX_CURVE_UAVS} UAVs."
        )

    def show_dots(self, dots: tuple[Point | None, ...]) -> None:
        with self._lock:
            self.dots = dots
            self._redraw()

    def _redraw(self) -> None:
        self.image.image = render(self.curve, self.dots, self.fleets)
        self.redraws += 1
