"""Live uPlot charts over the sliding window of a :class:`~.history.PlotHistory`."""

from __future__ import annotations

import contextlib

import numpy as np
import viser

from .history import PlotHistory, per_uav_series
from .scene import colors


def _hex(rgb: np.ndarray) -> str:
    return "#" + "".join(f"{int(c):02x}" for c in rgb)


PLACEHOLDER_T = np.array([0.0, 1e-3])


class PlotPanel:
    """Three charts: formation/tracking errors, thrust with the eps floor, attitude error."""

    def __init__(self, gui: viser.GuiApi, n: int, folder: object | None = None) -> None:
        self.gui = gui
        self.folder = folder  # rebuilt charts (a new UAV count) go back into this folder
        self.n = 0
        self.epsilon = np.zeros(n)
        self.handles: list[viser.GuiUplotHandle] = []
        self.rebuild(n)

    def _series(self, first: list[dict], names: list[str]) -> tuple[dict, ...]:
        palette = colors(len(names))
        per = [
            {"label": name, "stroke": _hex(palette[i]), "width": 1.5}
            for i, name in enumerate(names)
        ]
        return (
            {"label": "t (s)"},
            *first,
            *per,
        )

    def rebuild(self, n: int) -> None:
        for h in self.handles:
            h.remove()
        self.n = n
        names, _ = per_uav_series(np.zeros((1, n)), n)
        # Measured with viser 1.1.1: a uPlot created with empty arrays never draws later
        # updates, so each chart starts with two placeholder samples.
        empty = np.zeros(2)
        scales = {"x": {"time": False}}
        common = {"aspect": 1.6, "scales": scales}

        errors = self._series(
            [{"label": "max‖p_e,i − p_e,j‖", "stroke": "#000000", "width": 2.5}],
            [f"‖p_e‖ {k}" for k in names],
        )
        thrust = self._series(
            [{"label": "ε floor (min ε_i)", "stroke": "#d62728", "width": 2, "dash": [6, 4]}],
            [f"f {k}" for k in names],
        )
        angle = self._series([], [f"∠R̃ {k}" for k in names])

        def placeholder(series: tuple[dict, ...]) -> tuple[np.ndarray, ...]:
            return (PLACEHOLDER_T, *[empty] * (len(series) - 1))

        charts = (
            (errors, "Formation / tracking error (m)"),
            (thrust, "Thrust f_i (N)"),
            (angle, "Attitude error angle of R̃ (deg)"),
        )
        with self.folder if self.folder is not None else contextlib.nullcontext():  # type: ignore[attr-defined]
            self.handles = [
                self.gui.add_uplot(placeholder(series), series, title=title, **common)
                for series, title in charts
            ]

    def set_epsilon(self, epsilon: np.ndarray) -> None:
        self.epsilon = np.asarray(epsilon, dtype=float)

    def update(self, history: PlotHistory) -> None:
        if history.n != self.n:
            self.rebuild(history.n)
        t = history.t
        if len(t) < 2:
            return
        _, tracking = per_uav_series(history.tracking, history.n)
        _, thrust = per_uav_series(history.thrust, history.n)
        _, angle = per_uav_series(history.attitude_angle, history.n)
        eps = float(np.min(self.epsilon)) if len(self.epsilon) else 0.0
        eps_line = np.full(len(t), eps if np.isfinite(eps) else np.nan)
        self.handles[0].data = (t, history.disagreement, *tracking)
        self.handles[1].data = (t, eps_line, *thrust)
        self.handles[2].data = (t, *angle)
