"""The sweep: local processes and a Dask cluster give the same table; an interrupted sweep
resumes without redoing finished points; failures are rows, not crashes."""

from __future__ import annotations

from pathlib import Path

import distributed
import pytest

from formation_playground import Scenario, load_preset
from formation_playground.study.executors import Dask, InProcess, LocalProcesses
from formation_playground.study.grid import Grid
from formation_playground.study.store import ResultStore, Row
from formation_playground.study.sweep import RESULTS_FILE, TABLE_FILE, run_sweep


def disturbed_base() -> Scenario:
    """paper-nonsocial with UAV 5 started 12 m above its reference: with α = β = 3 a linear σ
    asks for more than g downwards (f_d3 <= 0) and diverges; the saturated σ does not."""
    s = load_preset("paper-nonsocial").model_dump()
    s["uavs"][4]["initial"] = {"position": [-2.0, -2.0, -12.0]}
    return Scenario.model_validate(s)


GRID = Grid.parse(
    {"alpha_beta": [1, 3], "sigma_bound": [1, "linear"], "duration": 3, "output_dt": 0.1}
)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Row]]:
    out = tmp_path_factory.mktemp("local")
    sweep = run_sweep(disturbed_base(), GRID, out, LocalProcesses(2), progress=False)
    return out, sweep.rows


def test_table_has_every_point_and_records_failures(local_sweep: tuple[Path, list[Row]]) -> None:
    out, rows = local_sweep
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    by_point = {(r["alpha"], r["sigma_bound"]): r for r in rows}
    diverged = by_point[(3.0, "linear")]
    assert diverged["status"] == "diverged"
    assert diverged["failure_uav"] == 5 and 0 <= diverged["failure_time"] < 3
    assert "f_d3" in diverged["failure_reason"]
    assert diverged["thrust_positive"] is False
    saturated = by_point[(3.0, 1.0)]
    assert saturated["status"] == "ok" and saturated["min_thrust"] > 0
    lines = (out / TABLE_FILE).read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith("index,key,scale,topology,sigma_bound,alpha")
    assert ",diverged," in lines[4]


def test_dask_cluster_gives_the_identical_table(
    local_sweep: tuple[Path, list[Row]], tmp_path: Path
) -> None:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        executor = Dask(cluster.scheduler_address)
        try:
            run_sweep(disturbed_base(), GRID, tmp_path, executor, progress=False)
        finally:
            executor.close()
    local_out, _ = local_sweep
    assert (tmp_path / TABLE_FILE).read_text() == (local_out / TABLE_FILE).read_text()


class InterruptError(Exception):
    pass


def test_resume_after_interruption_redoes_nothing_finished(tmp_path: Path) -> None:
    grid = Grid.parse({"alpha_beta": [0.5, 1, 2], "duration": 2, "output_dt": 0.1})
    base = load_preset("paper-social")
    first: list[str] = []

    def stop_after_two(key: str, row: Row) -> None:
        first.append(key)
        if len(first) == 2:
            raise InterruptError

    with pytest.raises(InterruptError):
        run_sweep(base, grid, tmp_path, InProcess(), progress=False, on_row=stop_after_two)
    assert not (tmp_path / TABLE_FILE).exists()  # no table until every point is done
    assert set(ResultStore(tmp_path / RESULTS_FILE).rows) == set(first)

    second: list[str] = []
    sweep = run_sweep(
        base, grid, tmp_path, InProcess(), progress=False, on_row=lambda k, r: second.append(k)
    )
    assert sweep.report.reused == 2 and sweep.report.computed == 1
    assert len(second) == 1 and second[0] not in first
    assert len((tmp_path / RESULTS_FILE).read_text().splitlines()) == 3
    assert [r["alpha"] for r in sweep.rows] == [0.5, 1.0, 2.0]  # grid order, not finish order
    third = run_sweep(base, grid, tmp_path, InProcess(), progress=False)
    assert third.report.computed == 0 and third.report.reused == 3
