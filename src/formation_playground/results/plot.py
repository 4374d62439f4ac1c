"""A run's own figure (``Result.plot()``): |p_e,i|, the formation disagreement, f_i with its
Proposition 15 floors and the attitude error angle of R~ over time, drawn with matplotlib's
object API (no pyplot, no global backend switch: a notebook's inline backend is left alone)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ..maths import so3
from ..maths.jets import Array
from ..scenario.guarantee import certify
from ..scenario.scenario import Scenario
from .metrics import Metrics, disagreement

DPI = 100


class Run(Protocol):
    """What the figures read of a run: a Result's arrays (result.py), its scenario and metrics."""

    scenario: Scenario
    metrics: Metrics
    t: Array
    p_e: Array
    thrust: Array
    attitude_error: Array


def palette(n: int) -> list[Any]:
    cmap = matplotlib.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def run_figure(result: Run) -> Figure:
    """One run, for a notebook (``Result.plot``): the three rows of :func:`error_curves`,
    then the attitude error angle of R~ (19) per UAV."""
    fig = Figure(figsize=(7.5, 10.5), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    run_curves(axes[:3], result.scenario.name, result)
    colors = palette(result.p_e.shape[1])
    angle = np.degrees(so3.angle(result.attitude_error))
    for i in range(angle.shape[1]):
        axes[3].plot(result.t, angle[:, i], color=colors[i], lw=1.1)
    axes[3].set_ylabel("angle of R̃_i, deg")
    axes[3].grid(alpha=0.3)
    axes[2].set_xlabel("")
    axes[3].set_xlabel("t, s")
    return fig


def displayable(fig: Figure) -> Figure:
    """``fig``, after making sure a running notebook shows Figures returned from a cell.

    The figures here are built without pyplot, so that they appear exactly once and never touch
    the global backend; IPython shows such a Figure only once a formatter for it is registered,
    which pyplot's inline backend does only after a pyplot figure was drawn.
    """
    import sys

    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    if shell is not None:
        png = shell.display_formatter.formatters["image/png"]
        try:
            png.lookup_by_type(Figure)
        except KeyError:
            from IPython.core.pylabtools import select_figure_formats

            select_figure_formats(shell, {"png"})
    return fig


def run_curves(axes: Sequence[Any], title: str, r: Run) -> None:
    """|p_e,i|, the disagreement and the thrust with its floors, on three axes."""
    n = r.p_e.shape[1]
    colors = palette(n)
    err = np.linalg.norm(r.p_e, axis=-1)
    ax = axes[0]
    for i in range(n):
        ax.plot(r.t, err[:, i], color=colors[i], lw=1.3, label=f"UAV {i + 1}")
    ax.set_ylabel("‖p_e,i‖, m")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1]
    ax.plot(r.t, disagreement(r.p_e), color="k", lw=1.3)
    tol = r.scenario.metrics.formation_tolerance
    ax.axhline(tol, color="gray", ls=":", lw=1, label=f"tolerance {tol:g} m")
    if r.metrics.formation_time is not None:
        ax.axvline(r.metrics.formation_time, color="tab:green", ls="--", lw=1, label="formed")
    ax.set_yscale("log")
    ax.set_ylabel("max_ij ‖p_e,i − p_e,j‖, m")
    ax.legend(fontsize=7)
    ax = axes[2]
    for i in range(n):
        ax.plot(r.t, r.thrust[:, i], color=colors[i], lw=1.1)
    eps = certify(r.scenario).epsilon
    for i in range(n):
        if eps[i] > 0:
            ax.axhline(eps[i], color=colors[i], ls="--", lw=0.8)
    uncertified = int(np.sum(eps <= 0))
    note = (
        f"dashed: ε_i (Prop. 15); {uncertified} UAV(s) not certified"
        if uncertified
        else ("dashed: ε_i, the guaranteed floor (Prop. 15)")
    )
    ax.axhline(0, color="red", lw=0.8)
    ax.set_ylabel("thrust f_i, N")
    ax.set_xlabel("t, s")
    ax.set_title(note, fontsize=8)
    ax.set_ylim(bottom=min(0.0, float(r.thrust.min())) - 0.5)
    for ax in axes:
        ax.grid(alpha=0.3)
