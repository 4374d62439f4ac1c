"""The CLI as a user runs it: exit codes, printed messages, files written. A run and a stall
go through a real subprocess (``python -m formation_playground``, what the entry point
runs); the other cases call the same ``main`` in this process (a subprocess costs a second of
start-up each: imports and numba's cache)."""

import contextlib
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import support
from formation_playground import load_preset
from formation_playground.results.result import ARRAYS

DATA = support.DATA


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "formation_playground", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def main(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """``formation-playground *args`` in this process, with its output and exit code."""
    from formation_playground.commands.cli import main as cli_main

    out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            if cwd is not None:
                os.chdir(cwd)
            code = cli_main(list(args))
        finally:
            os.chdir(here)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def test_run_preset_prints_metrics_and_writes_npz(tmp_path):
    out = tmp_path / "run.npz"
    p = cli("run", "--preset", "paper-social", "--duration", "2", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "formation time" in p.stdout and "social measure" in p.stdout
    data = np.load(out)
    for name in ARRAYS:
        assert name in data.files
    assert data["position"].shape == (201, 5, 3)
    assert data["attitude"].shape == (201, 5, 3, 3)
    assert data["thrust"].shape == (201, 5)
    scenario = json.loads(str(data["scenario"]))
    assert scenario["name"] == "paper-social" and scenario["duration"] == 2.0
    assert "social" in json.loads(str(data["metrics"]))
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]  # no temporary left behind


def test_run_file_with_non_certified_settings_warns(tmp_path):
    f = tmp_path / "s.json"
    f.write_text(load_preset("paper-nonsocial").model_copy(update={"duration": 0.5}).to_json())
    p = main("run", str(f), "--quiet")
    assert p.returncode == 0, p.stderr
    assert "warning: Proposition 15 does not apply: UAV 2: saturation bound 10" in p.stderr


def test_bad_file_names_the_field_and_writes_nothing(tmp_path):
    s = json.loads(load_preset("paper-social").to_json())
    s["position_edges"].append([4, 7])
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(s))
    out = tmp_path / "out.npz"
    p = main("run", str(f), "--out", str(out))
    assert p.returncode == 2
    assert "position_edges[4] = [4, 7]: index 7 does not exist" in p.stderr
    assert not out.exists()


def test_diverging_run_stops_with_time_and_uav_and_writes_nothing(tmp_path):
    s = json.loads(load_preset("paper-social").to_json())
    s["controller"]["sigma"] = {"kind": "linear", "k0": 4.0}
    s["uavs"][4]["initial"] = {"position": [-2.0, -2.0, -15.0]}
    f = tmp_path / "diverge.json"
    f.write_text(json.dumps(s))
    out = tmp_path / "out.npz"
    p = main("run", str(f), "--out", str(out), "--quiet")
    assert p.returncode == 3
    assert "run diverged at t = 0.0000 s, UAV 5: thrust direction left the half-space" in p.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [f]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "--preset", "nope"], "no preset 'nope'"),
        (["run", "missing.json"], "No such file"),
        (["run", "--preset", "paper-social", "--duration", "-1"], "duration"),
        (["run", "--preset", "paper-social", "--out", "/no/such/dir/x.npz"], "does not exist"),
    ],
)
def test_bad_arguments_get_clear_errors(args, message, tmp_path):
    p = main(*args, cwd=tmp_path)
    assert p.returncode == 2
    assert message in p.stderr


def test_presets_and_schema():
    p = main("presets")
    assert p.returncode == 0
    names = [line.split()[0] for line in p.stdout.splitlines()]
    assert {"paper-social", "paper-nonsocial", "loop", "circle"} <= set(names)
    s = main("schema")
    assert s.returncode == 0
    schema = json.loads(s.stdout)
    assert "uavs" in schema["properties"]


def test_divergence_between_output_samples_is_caught_not_stalled(tmp_path):
    """A linear-sigma start that crosses f_d3 = 0 between two output samples (0.25 s apart):
    every accepted DOP853 step is checked, so the run stops with an error instead of creeping
    towards the singularity of (17b). The subprocess timeout turns a stall into a failure."""
    p = subprocess.run(
        [sys.executable, "-m", "formation_playground", "run", str(DATA / "linear-stall.json"),
         "--quiet"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 3, p.stderr
    assert "thrust direction left the half-space f_d3 > 0" in p.stderr
    t = float(p.stderr.split("run diverged at t = ")[1].split(" s")[0])
    assert 0.2 < t < 0.3  # where the fixed-step RK4 run reports it too
