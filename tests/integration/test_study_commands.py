"""The sweep and montecarlo commands: clear errors for bad input, and the files they write."""

from __future__ import annotations

import json
from pathlib import Path

import distributed
import pytest

from formation_playground.commands.cli import main
from formation_playground.study import executors


def test_sweep_bad_grid_flag_names_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sweep", "--alpha", "1,-2", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert (
        "invalid sweep grid" in err and "alpha.1: Input should be greater than or equal to 0" in err
    )
    assert main(["sweep", "--topology", "chain,tree", "--out", str(tmp_path / "s")]) == 2
    assert "topology.1" in capsys.readouterr().err
    assert main(["sweep", "--out", str(tmp_path / "s")]) == 2
    assert "the grid is empty" in capsys.readouterr().err
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps({"sigma_bound": [0]}))
    assert main(["sweep", "--grid", str(grid), "--out", str(tmp_path / "s")]) == 2
    assert "sigma_bound.0" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()  # nothing written for a bad spec


def test_montecarlo_command_writes_everything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mc"
    args = ["montecarlo", "-n", "1", "--seed", "3", "--baseline", "linear", "--workers", "1"]
    args += ["--duration", "0.5", "--output-dt", "0.1", "--position-radius", "8", "--quiet"]
    assert main([*args, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "baseline: linear σ" in text and "formation-playground run FILE.json" in text
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["variants"]) == {"design", "linear"}
    assert summary["variants"]["linear"]["runs"] == 1
    assert (out / "montecarlo.csv").read_text().count("\n") == 3
    assert (out / "histograms.png").read_bytes()[:4] == b"\x89PNG"
    assert list((out / "worst").glob("worst-seed3-00000.json"))
    # Resuming a finished run recomputes nothing.
    assert main([*args, "--out", str(out)]) == 0
    assert "0 runs in" in capsys.readouterr().out


def test_montecarlo_bad_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["montecarlo", "--mass", "2,1", "--out", str(tmp_path)]) == 2
    assert "mass: need 0 < min <= max" in capsys.readouterr().err
    assert main(["montecarlo", "-n", "0", "--out", str(tmp_path)]) == 2
    assert "samples" in capsys.readouterr().err


def test_montecarlo_on_dask_is_one_extra_flag(tmp_path: Path) -> None:
    args = ["montecarlo", "-n", "2", "--seed", "5", "--baseline", "linear", "--quiet"]
    args += ["--duration", "1", "--output-dt", "0.1", "--no-figures"]
    assert main([*args, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        flag = ["--scheduler", cluster.scheduler_address]
        assert main([*args, *flag, "--out", str(tmp_path / "dask")]) == 0
    local = (tmp_path / "local" / "montecarlo.csv").read_text()
    assert (tmp_path / "dask" / "montecarlo.csv").read_text() == local


def test_unreachable_scheduler_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", "0.5s")  # port 9 refuses at once
    args = ["sweep", "--alpha-beta", "1", "--out", str(tmp_path / "s")]
    assert main([*args, "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
