"""The trade-off curve as a picture in the panel (matplotlib Agg, drawn off the sim thread).

x: the social measure (mean departure from the own reference, m); y: the formation time and
the tracking time (s). A setting whose time never settles within the run is drawn on the
top edge with an open marker ("never"). Each fleet's current setting is a large dot in its
colour, so moving a gain slider moves the dot along (or off) the curve.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np
import viser
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .fleet import FleetSpec
from .tradeoff import Curve, Point

SIZE_PX = (760, 520)
DPI = 100
LABELLED_GAINS = (0.1, 1.0, 10.0)


def _rgb(color: Sequence[int]) -> tuple[float, float, float]:
    return tuple(c / 255 for c in color)  # type: ignore[return-value]


def _times(points: Sequence[Point], field: str, ceiling: float) -> tuple[np.ndarray, np.ndarray]:
    values = [getattr(p, field) for p in points]
    never = np.array([v is None for v in values])
    return np.array([ceiling if v is None else v for v in values], dtype=float), never


def render(
    curve: Curve | None, dots: Sequence[Point | None], fleets: Sequence[FleetSpec]
) -> np.ndarray:
    """An RGB image (H, W, 3) of the curve and the dots."""
    fig = Figure(figsize=(SIZE_PX[0] / DPI, SIZE_PX[1] / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlabel("social measure: mean departure from own reference (m)", fontsize=11)
    ax.set_ylabel("time to settle (s)", fontsize=11)
    ceiling = curve.duration if curve is not None else 30.0
    if curve is None:
        ax.text(0.5, 0.5, "computing the curve…", ha="center", va="center", fontsize=14,
                transform=ax.transAxes)  # fmt: skip
    else:
        ok = [p for p in curve.points if p.status == "ok" and p.social is not None]
        ok.sort(key=lambda p: p.social)  # type: ignore[arg-type, return-value]
        x = np.array([p.social for p in ok], dtype=float)
        for field, style, name in (
            ("formation_time", "-", "formation time (group closes up)"),
            ("tracking_time", "--", "tracking time (back on own paths)"),
        ):
            y, never = _times(ok, field, ceiling)
            ax.plot(x, y, style, color="0.25", lw=2, label=name, zorder=2)
            ax.plot(x[~never], y[~never], "o", color="0.25", ms=3, zorder=2)
            if never.any():
                ax.plot(x[never], y[never], "^", mfc="white", color="0.25", ms=6, zorder=2)
        for g in LABELLED_GAINS:
            p = min(ok, key=lambda q: abs(np.log(q.alpha / g)), default=None)
            if p is not None and p.formation_time is not None:
                ax.annotate(f"α=β={g:g}", (p.social, p.formation_time), textcoords="offset points",
                            xytext=(4, -14), fontsize=9, color="0.3")  # fmt: skip
        failed = len(curve.points) - len(ok)
        if failed:
            ax.text(0.99, 0.02, f"{failed} settings diverged or stalled (not drawn)",
                    ha="right", fontsize=9, transform=ax.transAxes)  # fmt: skip
        ax.set_ylim(0, ceiling * 1.08)
        ax.axhline(ceiling, color="0.6", lw=0.8, ls=":")
        ax.text(0.01, ceiling, f" never (> {ceiling:g} s)", va="bottom", fontsize=8,
                color="0.4", transform=ax.get_yaxis_transform())  # fmt: skip
    for spec, dot in zip(fleets, dots, strict=False):
        if dot is None or dot.social is None:
            continue
        c = _rgb(spec.color)
        for field, marker in (("formation_time", "o"), ("tracking_time", "s")):
            v = getattr(dot, field)
            ax.plot(dot.social, ceiling if v is None else v, marker, color=c, ms=13,
                    mec="black", mew=1.2, zorder=5)  # fmt: skip
        ax.plot([], [], "o", color=c, ms=10, mec="black",
                label=f"{spec.title or 'current'} (α={dot.alpha:.3g}, β={dot.beta:.3g})")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="upper right", framealpha=0.9)
    ax.set_title("Social vs fast: α = β from 0.1 to 10 (● formation, ■ tracking)", fontsize=11)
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

    def show_dots(self, dots: tuple[Point | None, ...]) -> None:
        with self._lock:
            self.dots = dots
            self._redraw()

    def _redraw(self) -> None:
        self.image.image = render(self.curve, self.dots, self.fleets)
        self.redraws += 1
