"""A parameter sweep: one run per grid point, a table of metrics and the trade-off figures.

Files in the output folder:

- ``points.jsonl``: the append-only results file (one line per finished point, keyed by a hash
  of the point and its scenario, with the scenario's fingerprint and a checksum); it is what
  makes an interrupted sweep resume (store.py: a line that cannot be trusted runs again);
- ``sweep.csv``: the table, one row per grid point in grid order, failures included; written
  atomically once every point is done;
- ``tradeoff.png`` and ``formation_time.png`` (when figures are asked for).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scenario.scenario import Scenario
from .batch import BatchReport, Task, run_batch
from .executors import Executor
from .grid import COMMUNICATION_AXES, Grid, point_scenario
from .outcome import COLUMNS, DEFAULT_TIMEOUT, check_row, simulate_row
from .store import ResultStore, Row, csv_text, fingerprint, task_key, write_atomic

RESULTS_FILE = "points.jsonl"
TABLE_FILE = "sweep.csv"
#: Grid axes as table columns; ``alpha`` and ``beta`` hold the values actually flown (the mean
#: over UAVs when they differ), whichever way the grid set them.
POINT_COLUMNS = ("index", "key", "scale", "topology", "sigma_bound", "alpha", "beta")
TABLE_COLUMNS = POINT_COLUMNS + COLUMNS


def table_columns(grid: Grid) -> tuple[str, ...]:
    """The table's columns: the communication axes only when the grid has them (so a sweep
    without them writes the table it always did)."""
    links = tuple(a for a in COMMUNICATION_AXES if a in grid.axes())
    return POINT_COLUMNS + links + COLUMNS


def sweep_point(arg: tuple[str, float | None]) -> Row:
    """The task of one point (top level, so that processes and Dask workers can run it)."""
    scenario_json, timeout = arg
    return simulate_row(Scenario.model_validate_json(scenario_json), timeout)


@dataclass(frozen=True)
class Sweep:
    rows: list[Row]  # table rows in grid order
    report: BatchReport
    table: Path


def plan(
    base: Scenario, grid: Grid, timeout: float | None = DEFAULT_TIMEOUT
) -> tuple[list[Row], list[Task]]:
    """The table's point columns and the task of each grid point (validated up front, so a bad
    point fails before anything runs)."""
    heads, tasks = [], []
    for index, point in enumerate(grid.points()):
        scenario = point_scenario(base, grid, point)
        dump = scenario.model_dump(mode="json")
        key = task_key({"point": point, "scenario": dump})
        heads.append(
            {
                "index": index,
                "key": key,
                "scale": point.get("scale"),
                "topology": point.get("topology"),
                "sigma_bound": point.get("sigma_bound"),
                "alpha": _mean([u.alpha for u in scenario.uavs]),
                "beta": _mean([u.beta for u in scenario.uavs]),
                **{a: point[a] for a in COMMUNICATION_AXES if a in point},
            }
        )
        tasks.append(Task(key, (scenario.model_dump_json(), timeout), fingerprint(dump)))
    return heads, tasks


def _mean(values: list[float]) -> float:
    """The value when all are equal (exactly, no rounding), else the mean."""
    return values[0] if len(set(values)) == 1 else float(np.mean(values))


def run_sweep(
    base: Scenario,
    grid: Grid,
    out_dir: str | Path,
    executor: Executor,
    progress: bool = True,
    on_row: Callable[[str, Row], None] | None = None,
    timeout: float | None = DEFAULT_TIMEOUT,
) -> Sweep:
    """Run every unfinished point of ``grid`` on ``executor``; write and return the table.

    ``timeout`` is the wall-time limit of one run in s (None: no limit)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    heads, tasks = plan(base, grid, timeout)
    store = ResultStore(out / RESULTS_FILE, check_row)
    report = run_batch(
        tasks,
        sweep_point,
        store,
        executor,
        label="sweep",
        progress=progress,
        on_row=on_row,
        timeout=timeout,
    )
    rows = [{**head, **report.rows[head["key"]]} for head in heads]
    table = write_atomic(out / TABLE_FILE, csv_text(rows, table_columns(grid)))
    return Sweep(rows=rows, report=report, table=table)


def summary(rows: list[Row]) -> str:
    """A few lines for the terminal: counts of outcomes and the extremes of the trade-off."""
    ok = [r for r in rows if r["status"] == "ok"]
    stalled = [r for r in rows if r["status"] == "timeout"]
    refused = [r for r in rows if r["status"] == "failed"]
    lines = [
        f"{len(rows)} points: {len(ok)} ran to the end, "
        f"{len(rows) - len(ok) - len(stalled) - len(refused)} diverged, {len(stalled)} timed out"
        + (f", {len(refused)} failed (refused before running)" if refused else "")
    ]
    for r in rows:
        if r["status"] == "diverged":
            lines.append(
                f"  point {r['index']} ({_label(r)}): diverged at t = {r['failure_time']:.3f} s, "
                f"UAV {r['failure_uav']}: {r['failure_reason']}"
            )
        elif r["status"] in ("timeout", "failed"):
            lines.append(f"  point {r['index']} ({_label(r)}): {r['failure_reason']}")
    if ok:
        social = max(ok, key=lambda r: r["social"])
        lines.append(
            f"  most social: point {social['index']} ({_label(social)}), {social['social']:.3f} m"
        )
        timed = [r for r in ok if r["tracking_time"] is not None]
        if timed:
            fast = min(timed, key=lambda r: r["tracking_time"])
            lines.append(
                f"  fastest tracking: point {fast['index']} ({_label(fast)}), "
                f"{fast['tracking_time']:.2f} s"
            )
    return "\n".join(lines)


def _label(row: dict[str, Any]) -> str:
    parts = [f"α={row['alpha']:.3g}", f"β={row['beta']:.3g}"]
    if row.get("topology"):
        parts.append(str(row["topology"]))
    if row.get("sigma_bound") is not None:
        parts.append(f"σ {row['sigma_bound']}")
    units = {"rate": " Hz", "delay": " s", "loss": "", "range": " m", "messages": ""}
    for axis in COMMUNICATION_AXES:
        if row.get(axis) is not None:
            parts.append(f"{axis} {row[axis]}{units[axis]}")
    return ", ".join(parts)
