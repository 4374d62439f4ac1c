"""Sweeps over the links (rate, delay, loss, range, messages): each point is the scenario with
that communication section, run as simulate() runs it; a Dask cluster gives the same table."""

from __future__ import annotations

import distributed
import numpy as np
import pytest

from formation_playground import load_preset
from formation_playground.simulation import simulate
from formation_playground.study.executors import Dask, InProcess
from formation_playground.study.grid import Grid, GridError, point_scenario
from formation_playground.study.sweep import TABLE_FILE, run_sweep

GRID = Grid.parse(
    {"rate": [10, 40], "loss": [0, 0.3], "hold": "taylor", "seed": 4, "duration": 4,
     "output_dt": 0.05}
)  # fmt: skip


def test_points_carry_the_communication_section_and_use_the_hybrid_integrator():
    base = load_preset("paper-social")
    points = GRID.points()
    assert len(points) == 4
    for point in points:
        s = point_scenario(base, GRID, point)
        c = s.communication
        assert (c.rate, c.hold, c.seed) == (point["rate"], "taylor", 4)
        assert c.loss.p == point["loss"]
        assert s.integrator.method == "rk4" and s.integrator.dt == base.integrator.dt


def test_a_point_the_links_cannot_have_names_the_point_and_the_reason():
    grid = Grid.parse({"delay": [0.1], "duration": 2})
    with pytest.raises(GridError) as info:
        point_scenario(load_preset("paper-social"), grid, grid.points()[0])
    assert "delay=0.1" in str(info.value) and "needs a broadcast rate" in str(info.value)
    with pytest.raises(GridError) as info:
        Grid.parse({"loss": [1.5]})
    assert "loss" in str(info.value)


def test_sweep_rows_are_the_runs_and_dask_gives_the_same_table(tmp_path):
    base = load_preset("paper-social")
    local = run_sweep(base, GRID, tmp_path / "local", InProcess(), progress=False)
    header = (tmp_path / "local" / TABLE_FILE).read_text().splitlines()[0].split(",")
    assert header[7:9] == ["rate", "loss"]
    for row, point in zip(local.rows, GRID.points(), strict=True):
        assert (row["rate"], row["loss"]) == (point["rate"], point["loss"])
        direct = simulate(point_scenario(base, GRID, point))
        assert row["status"] == "ok"
        assert np.isclose(row["social"], direct.metrics.social, rtol=0, atol=1e-12)
    socials = {(r["rate"], r["loss"]): r["social"] for r in local.rows}
    assert socials[(10, 0.3)] != socials[(10, 0)]
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        executor = Dask(cluster.scheduler_address)
        try:
            run_sweep(base, GRID, tmp_path / "dask", executor, progress=False)
        finally:
            executor.close()
    assert (tmp_path / "dask" / TABLE_FILE).read_text() == (
        tmp_path / "local" / TABLE_FILE
    ).read_text()


def test_links_figure_draws_both_axes(tmp_path):
    from formation_playground.study import figures

    base = load_preset("paper-social")
    rows = []
    for axis in ("loss", "delay"):
        grid = Grid.parse({"alpha_beta": [3, 1 / 3], "rate": [20], axis: [0, 0.5],
                           "duration": 2, "output_dt": 0.1})  # fmt: skip
        rows += run_sweep(base, grid, tmp_path / axis, InProcess(), progress=False).rows
    path = figures.links(rows, tmp_path / "links.png")
    assert path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
