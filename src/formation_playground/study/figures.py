"""The study figures, drawn with matplotlib's object API (no pyplot, no display, no global
backend switch: importing this module in a notebook leaves its inline backend alone).

Every function takes plain data (a Result, or table rows) and writes one PNG atomically.
NED convention: z points down, so the figures plot altitude = -z ("up" is up on the page).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure

from ..results.plot import DPI, palette, run_curves
from .store import Row, savefig_atomic

if TYPE_CHECKING:
    from ..results.result import Result


def _save(fig: Figure, path: str | Path) -> Path:
    return savefig_atomic(fig, path, dpi=DPI, bbox_inches="tight")


def trajectories(result: Result, title: str, path: str | Path) -> Path:
    """The paper's Fig. 1/2: spatial trajectories of the UAVs (solid) and of their references
    (dashed) in 3-D with altitude -z; then each UAV's offset from its own reference in the
    formation frame, p_i - p_r,i = -p_e,i (7a), from above and from the side. There each
    reference is the origin: UAVs that leave it to meet a disturbed neighbour first (social
    behaviour) move away from 0 before all return together."""
    pos, ref = result.position, result.reference_position
    offset = -result.p_e  # p_i - p_r,i in F; NED, so altitude offset is -offset_z
    n = pos.shape[1]
    colors = palette(n)
    fig = Figure(figsize=(16, 5.2))
    grid = fig.add_gridspec(1, 3, width_ratios=(1.5, 1, 1), wspace=0.25)
    ax3 = fig.add_subplot(grid[0], projection="3d")
    top, side = fig.add_subplot(grid[1]), fig.add_subplot(grid[2])
    for i in range(n):
        c, label = colors[i], result.scenario.uavs[i].label or f"UAV {i + 1}"
        ax3.plot(pos[:, i, 0], pos[:, i, 1], -pos[:, i, 2], color=c, lw=1.6, label=label)
        ax3.plot(ref[:, i, 0], ref[:, i, 1], -ref[:, i, 2], color=c, lw=0.9, ls="--")
        ax3.scatter(pos[0, i, 0], pos[0, i, 1], -pos[0, i, 2], color=c, s=18, marker="o")
        for ax, (a, b, sign) in ((top, (0, 1, 1.0)), (side, (0, 2, -1.0))):
            ax.plot(offset[:, i, a], sign * offset[:, i, b], color=c, lw=1.4, label=label)
            ax.plot(offset[0, i, a], sign * offset[0, i, b], "o", color=c, ms=4)
    ax3.set_xlabel("x (north), m")
    ax3.set_ylabel("y (east), m")
    ax3.zaxis.set_rotate_label(False)
    ax3.set_zlabel("alt.\n−z, m", labelpad=12)
    ax3.view_init(elev=22, azim=-62)
    ax3.set_title("inertial (solid: UAV, dashed: its reference, dot: start)", fontsize=9)
    ax3.legend(fontsize=7, loc="upper left")
    top.set_xlabel("x offset, m")
    top.set_ylabel("y offset, m")
    top.set_title("offset from own reference p_i − p_r,i, from above (+: reference)", fontsize=9)
    side.set_xlabel("x offset, m")
    side.set_ylabel("altitude offset (−z), m")
    side.set_title("offset from own reference, from the side", fontsize=9)
    for ax in (top, side):
        ax.plot([0], [0], "k+", ms=12)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def error_curves(results: Mapping[str, Result], path: str | Path) -> Path:
    """Per run (a column each): |p_e,i| over time, the formation disagreement max_ij
    |p_e,i - p_e,j|, and the thrust f_i with the certified floor ε_i of Proposition 15."""
    runs = list(results.items())
    fig = Figure(figsize=(5.5 * len(runs), 8.5))
    axes = fig.subplots(3, len(runs), sharex="col", squeeze=False)
    for col, (title, r) in enumerate(runs):
        run_curves(axes[:, col], title, r)
    return _save(fig, path)


# ---- sweep ----------------------------------------------------------------------------------
def _groups(rows: Sequence[Row]) -> dict[str, list[Row]]:
    """Rows grouped by the non-gain axes (topology, σ bound), for one curve each."""
    groups: dict[str, list[Row]] = {}
    for r in rows:
        parts = []
        if r.get("topology"):
            parts.append(str(r["topology"]))
        if r.get("sigma_bound") is not None:
            b = r["sigma_bound"]
            parts.append("σ linear" if b == "linear" else f"σ ≤ {b}")
        groups.setdefault(", ".join(parts) or "scenario's graph and σ", []).append(r)
    return groups


def tradeoff(rows: Sequence[Row], path: str | Path) -> Path:
    """The trade-off curve: the social measure against the tracking time, one curve per
    topology and σ bound, each point labelled by its α (= β when scaled together)."""
    fig = Figure(figsize=(7.5, 5))
    ax = fig.subplots()
    failed = 0
    groups = _groups(rows)

    def spread(rs: list[Row]) -> float:
        social = [r["social"] for r in rs if r["status"] == "ok" and r["tracking_time"]]
        return max(social) - min(social) if social else -1.0

    # Label the points of one curve only (the widest): the curves share the same gains, and
    # labels on every curve pile up where the curves meet.
    labelled = max(groups, key=lambda name: spread(groups[name]))
    for (name, rs), color in zip(groups.items(), palette(len(groups)), strict=True):
        ok = [r for r in rs if r["status"] == "ok" and r["tracking_time"] is not None]
        failed += len(rs) - len(ok)
        ok.sort(key=lambda r: (r["alpha"], r["beta"]))
        x = [r["tracking_time"] for r in ok]
        y = [r["social"] for r in ok]
        # A curve when the points lie along one parameter (α and β scaled together); an α x β
        # grid is a cloud of points, and joining them would suggest an order that is not there.
        along_one = len({r["alpha"] for r in ok}) == len({(r["alpha"], r["beta"]) for r in ok})
        ax.plot(x, y, "o-" if along_one else "o", color=color, label=name, ms=5)
        for r in ok if name == labelled else []:
            ax.annotate(
                f"α={r['alpha']:.2g}" + ("" if r["alpha"] == r["beta"] else f",β={r['beta']:.2g}"),
                (r["tracking_time"], r["social"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("tracking time (max_i ‖p_e,i‖ settles), s, log scale")
    ax.set_ylabel("social measure: mean departure from own reference, m")
    note = f" ({failed} points diverged or never settled: not drawn)" if failed else ""
    ax.set_title("Tracking vs formation keeping" + note, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def formation_time(rows: Sequence[Row], path: str | Path) -> Path:
    """The formation time against α and against β, one curve per topology and σ bound (and per
    value of the other gain, when the grid sets α and β separately)."""
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2, sharey=True)
    groups = _groups(rows)
    for ax, gain, other in zip(axes, ("alpha", "beta"), ("beta", "alpha"), strict=True):
        curves: dict[str, list[Row]] = {}
        for name, rs in groups.items():
            # One curve per value of the other gain only when it varies independently (an
            # α x β grid); with α and β scaled together each α has one β and one curve.
            pairs: dict[float, set[float]] = {}
            for r in rs:
                pairs.setdefault(r[gain], set()).add(r[other])
            split = any(len(v) > 1 for v in pairs.values())
            for r in rs:
                sym = "β" if other == "beta" else "α"
                key = f"{name}, {sym}={r[other]:.3g}" if split else name
                curves.setdefault(key, []).append(r)
        for (name, rs), color in zip(curves.items(), palette(len(curves)), strict=True):
            ok = sorted(
                (r for r in rs if r["status"] == "ok" and r["formation_time"] is not None),
                key=lambda r: r[gain],
            )
            xs, ys = [r[gain] for r in ok], [r["formation_time"] for r in ok]
            ax.plot(xs, ys, "o-", color=color, label=name)
            bad = [r for r in rs if r["status"] != "ok" or r["formation_time"] is None]
            if bad:
                ax.plot([r[gain] for r in bad], [0] * len(bad), "x", color=color, ms=8)
        ax.set_xscale("log")
        ticks = sorted({r[gain] for r in rows})
        ax.set_xticks(ticks, [f"{v:.3g}" for v in ticks])
        ax.minorticks_off()
        ax.set_xlabel(f"{'α' if gain == 'alpha' else 'β'} (mean over UAVs)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("formation time, s (x at 0: never formed / diverged)")
    fig.suptitle("Formation time against the weights on the own reference")
    return _save(fig, path)


# ---- Monte Carlo ------------------------------------------------------------------------------
def montecarlo(rows: Sequence[Row], path: str | Path) -> Path:
    """Four panels: histograms of the settling time and of the minimum thrust (design and linear
    baseline); the settling time against how hard the start was (initial tilt, or the position
    offset when every start is upright); and when the linear baseline lost f_d3 > 0."""
    fig = Figure(figsize=(12, 8.5))
    axes = fig.subplots(2, 2)
    design = [r for r in rows if r["variant"] == "design"]
    linear = [r for r in rows if r["variant"] == "linear"]
    variants_ = ((design, "design", "tab:blue"), (linear, "linear σ", "tab:red"))
    ax = axes[0, 0]
    for rs, label, color in variants_:
        times = [r["tracking_time"] for r in rs if r["converged"]]
        if rs:
            ax.hist(
                times,
                bins=25,
                alpha=0.6,
                color=color,
                label=f"{label}: {len(times)}/{len(rs)} converged",
            )
    ax.set_xlabel("settling time (tracking time), s")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    ax.set_title("Settling time of the converged runs", fontsize=10)
    ax = axes[0, 1]
    for rs, label, color in variants_:
        ok = [r["min_thrust"] for r in rs if r["status"] == "ok"]
        lost = sum(1 for r in rs if r["thrust_positive"] is False)
        if rs:
            ax.hist(
                ok,
                bins=25,
                alpha=0.6,
                color=color,
                label=f"{label}: thrust lost in {lost}/{len(rs)}",
            )
    eps = [r["min_epsilon"] for r in design if np.isfinite(r["min_epsilon"])]
    if eps and min(eps) > 0:
        ax.axvline(
            min(eps), color="k", ls="--", lw=1, label=f"certified floor ε = {min(eps):.2f} N"
        )
    ax.axvline(0, color="red", lw=1)
    ax.set_xlabel("minimum thrust over the run and the UAVs, N")
    ax.legend(fontsize=8)
    ax.set_title("Minimum thrust (runs that diverged have none)", fontsize=10)
    ax = axes[1, 0]
    tilts = [r["max_initial_tilt_deg"] for r in design]
    by_tilt = bool(tilts) and max(tilts) - min(tilts) > 1.0
    feature = "max_initial_tilt_deg" if by_tilt else "max_position_offset"
    settled = [r["tracking_time"] for r in design if r["converged"]]
    top = 1.05 * max(settled) if settled else 1.0  # where the runs that never settled are drawn
    for outcome, color in OUTCOME_COLORS:
        sel = [r for r in design if _outcome(r) == outcome]
        if sel:
            y = [r["tracking_time"] if outcome == "converged" else top for r in sel]
            ax.scatter(
                [r[feature] for r in sel],
                y,
                color=color,
                s=10,
                alpha=0.6,
                label=f"design: {outcome} ({len(sel)})",
            )
    if by_tilt:
        ax.axvline(90, color="gray", ls=":", lw=1)
    ax.set_xlabel(
        "largest initial tilt from the reference, deg (> 90: upside down)"
        if by_tilt
        else "largest initial position offset, m"
    )
    ax.set_ylabel("settling time, s (top row: did not settle in the run)")
    ax.set_title("How hard the start was", fontsize=10)
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    failed = [r for r in linear if r["status"] == "diverged"]
    if linear:
        ax.hist(
            [r["failure_time"] for r in failed],
            bins=25,
            color="tab:red",
            alpha=0.7,
            label=f"linear σ: {len(failed)}/{len(linear)} diverged (f_d3 ≤ 0)",
        )
        survived = [r for r in linear if r["status"] == "ok"]
        ax.set_title(
            f"When the linear baseline failed ({len(survived)} flew to the end)", fontsize=10
        )
        ax.legend(fontsize=8)
    else:
        ax.set_title("No baseline run (use --baseline linear)", fontsize=10)
    ax.set_xlabel("time of divergence, s")
    ax.set_ylabel("samples")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


OUTCOME_COLORS = (
    ("converged", "tab:green"),
    ("not converged", "tab:orange"),
    ("diverged", "tab:red"),
    ("timed out", "tab:purple"),
)


def _outcome(r: Row) -> str:
    if r["status"] == "timeout":
        return "timed out"
    if r["status"] != "ok":
        return "diverged"
    return "converged" if r["converged"] else "not converged"


# ---- baseline -------------------------------------------------------------------------------
def baseline(traces: Sequence[Any], title: str, path: str | Path) -> Path:
    """One column per trace (``baseline.Trace``): thrust f_i, the vertical component f_d3 of the
    desired thrust direction, and |u_e,i| against the capacity f_r,i^min/m_i; a divergence is
    marked where the run stops."""
    fig = Figure(figsize=(5.5 * len(traces), 8.5))
    axes = fig.subplots(3, len(traces), sharex=True, squeeze=False)
    for col, tr in enumerate(traces):
        n = tr.thrust.shape[1]
        colors = palette(n)
        for i in range(n):
            axes[0, col].plot(tr.t, tr.thrust[:, i], color=colors[i], lw=1.1, label=f"UAV {i + 1}")
            axes[1, col].plot(tr.t, tr.fd3[:, i], color=colors[i], lw=1.1)
            axes[2, col].plot(tr.t, tr.u_e[:, i], color=colors[i], lw=1.1)
            axes[2, col].axhline(tr.capacity[i], color=colors[i], ls="--", lw=0.7)
        axes[0, col].axhline(0, color="red", lw=0.8)
        axes[1, col].axhline(0, color="red", lw=0.8)
        if tr.failure is not None:
            f = tr.failure
            for ax in axes[:, col]:
                ax.axvline(f.t, color="red", ls=":", lw=1.2)
            axes[1, col].plot([f.t], [tr.fd3[-1, f.uav]], "x", color="red", ms=10, mew=2)
            status = f"diverged at t = {f.t:.2f} s (UAV {f.uav + 1}: f_d3 ≤ 0)"
        else:
            status = f"flew to the end; min f = {tr.thrust.min():.2f} N"
        axes[0, col].set_title(f"{tr.label}\n{status}", fontsize=10)
        axes[0, col].set_ylabel("thrust f_i, N")
        axes[1, col].set_ylabel("f_d,i3 (needs > 0)")
        axes[2, col].set_ylabel("‖u_e,i‖, m/s² (dashed: f_r,min/m)")
        axes[2, col].set_yscale("log")
        axes[2, col].set_xlabel("t, s")
        axes[0, col].legend(fontsize=7, ncol=2)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


# ---- the links ---------------------------------------------------------------------------------
def links(rows: Sequence[Row], path: str | Path) -> Path:
    """Formation time, social measure and min thrust against the packet loss (top) and the
    delay (bottom), one curve per gain setting (α = β). Rows are sweep rows with a ``loss``
    or a ``delay`` column; a run that never formed or diverged is an x on the axis."""
    fig = Figure(figsize=(13, 7), layout="constrained")
    axes = fig.subplots(2, 3)
    quantities = (
        ("formation_time", "formation time, s (x at 0: never formed)"),
        ("social", "social measure, m"),
        ("min_thrust", "min thrust min_i,t f_i, N (x at 0: diverged)"),
    )
    for row_axes, axis, unit in zip(axes, ("loss", "delay"), ("packet loss p", "delay, s"),
                                    strict=True):  # fmt: skip
        chosen = [r for r in rows if r.get(axis) is not None]
        gains = sorted({r["alpha"] for r in chosen}, reverse=True)
        for ax, (key, label) in zip(row_axes, quantities, strict=True):
            for gain, color in zip(gains, palette(len(gains)), strict=True):
                rs = sorted((r for r in chosen if r["alpha"] == gain), key=lambda r: r[axis])
                ok = [r for r in rs if r["status"] == "ok" and r[key] is not None]
                name = f"α = β = {gain:.3g}" + (" (non-social)" if gain > 1 else " (social)")
                ax.plot([r[axis] for r in ok], [r[key] for r in ok], "o-", color=color,
                        label=name, ms=4)  # fmt: skip
                bad = [r for r in rs if r not in ok]
                if bad:
                    ax.plot([r[axis] for r in bad], [0] * len(bad), "x", color=color, ms=9)
            ax.set_xlabel(unit)
            ax.set_ylabel(label, fontsize=9)
            ax.grid(alpha=0.3)
        row_axes[0].legend(fontsize=8)
    rate = {r.get("rate") for r in rows} - {None}
    fig.suptitle(
        "The paper's run over sampled links"
        + (f" ({', '.join(f'{x:g}' for x in sorted(rate))} Hz)" if rate else "")
        + ": Bernoulli loss (top), constant delay (bottom)"
    )
    return _save(fig, path)
