"""Bounded step counts, Ctrl-C within about a second (compiled runs
included), and the memory guard (estimate before running; refuse; the user may raise it)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import support
from formation_playground import simulate
from formation_playground.commands.cli import main
from formation_playground.errors import OutputTooLargeError, StepLimitError
from formation_playground.scenario import presets
from formation_playground.scenario.budget import output_bytes


def test_the_output_estimate_is_the_memory_the_arrays_take() -> None:
    for n, duration, dt in ((3, 2.0, 0.05), (3, 1.0, 0.03), (5, 0.7, 0.01)):
        uavs = [{"shape": [float(i), 0.0, 0.0]} for i in range(n)]
        s = support.scenario(uavs=uavs, position_edges=[[0, 1]], duration=duration, output_dt=dt)
        result = simulate(s)
        actual = sum(a.nbytes for a in result.arrays().values())  # what was really allocated
        assert output_bytes(s) == actual, (n, duration, dt)


def test_too_large_a_run_is_refused_before_it_starts_and_the_limit_can_be_raised() -> None:
    s = support.scenario(duration=2.0, output_dt=0.01)
    need = output_bytes(s)
    with pytest.raises(OutputTooLargeError) as info:
        simulate(s, max_output_bytes=need - 1)
    message = str(info.value)
    assert "output_dt" in message and "--max-output-gb" in message
    assert simulate(s, max_output_bytes=need).t.shape == (201,)


def test_the_default_limit_refuses_a_long_run_with_a_hint(capsys) -> None:
    # duration 1e5 s at the default output_dt: about 19 GiB of arrays
    assert main(["run", "--preset", "paper-social", "--duration", "100000", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "19.2 GiB" in err and "set output_dt to" in err and "Traceback" not in err


def test_the_environment_variable_sets_the_limit(monkeypatch) -> None:
    s = support.scenario(duration=2.0, output_dt=0.01)
    monkeypatch.setenv("FORMATION_PLAYGROUND_MAX_OUTPUT_GB", str(output_bytes(s) / 2**30 / 2))
    with pytest.raises(OutputTooLargeError):
        simulate(s)


def test_step_limits_say_what_to_change() -> None:
    s = support.scenario(duration=2.0, integrator={"method": "rk4", "dt": 1e-4})
    with pytest.raises(StepLimitError) as info:
        simulate(s, max_steps=1000)  # 20 000 steps needed: refused before running
    assert "integrator.dt" in str(info.value) and "--max-steps" in str(info.value)
    s = support.scenario(duration=2.0, integrator={"method": "dop853", "rtol": 1e-12})
    with pytest.raises(StepLimitError) as info:
        simulate(s, max_steps=1)  # it needs 3
    assert "rtol" in str(info.value)


def test_sweep_records_a_refused_point_as_failed_and_goes_on(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FORMATION_PLAYGROUND_MAX_OUTPUT_GB", "1e-6")  # 1 kB: every point
    out = tmp_path / "sweep"
    argv = ["sweep", "--preset", "paper-social", "--alpha-beta", "1,3", "--duration", "2",
            "--workers", "1", "--quiet", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("output_dt" in r["failure_reason"] for r in rows)
    assert "2 failed (refused before running)" in capsys.readouterr().out


def test_montecarlo_records_a_refused_sample_as_failed_and_goes_on(tmp_path, monkeypatch):
    monkeypatch.setenv("FORMATION_PLAYGROUND_MAX_OUTPUT_GB", "1e-6")
    out = tmp_path / "mc"
    argv = ["montecarlo", "--preset", "paper-social", "-n", "2", "--duration", "2",
            "--workers", "1", "--quiet", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["variants"]["design"]["failed"] == 2


# ---- Ctrl-C inside a compiled run ---------------------------------------------------------------
def _interrupt_after_progress(argv: list[str], env: dict[str, str]) -> tuple[int, float, str]:
    """Start the CLI, wait until its progress line shows the run under way, send SIGINT and
    return (exit code, seconds from SIGINT to exit, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "formation_playground", *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, **env},
        # as from a terminal: a suite started in the background (`.ci/run &`) has SIGINT
        # ignored, and a child inherits that, so Ctrl-C would never reach the run
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    err = bytearray()
    running = threading.Event()

    def read() -> None:
        while chunk := proc.stderr.read1(4096):  # type: ignore[union-attr]
            err.extend(chunk)
            if b"elapsed" in err:
                running.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert running.wait(240), f"the run never started: {bytes(err)!r}"
        time.sleep(0.3)  # the progress line comes from inside the run: well inside it by now
        assert proc.poll() is None, "the run ended before it could be interrupted"
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=5)
    return code, took, bytes(err).decode(errors="replace")


@pytest.mark.parametrize(
    "integrator",
    [
        pytest.param({"method": "dop853", "rtol": 1e-13, "atol": 1e-15}, id="dop853"),
        # a second real process: RKMK4's chunks, in the whole suite
        pytest.param({"method": "rk4", "dt": 1e-5}, id="rk4", marks=pytest.mark.slow),
    ],
)
def test_ctrl_c_stops_a_compiled_run_within_about_a_second(tmp_path: Path, integrator) -> None:
    data = json.loads(presets.text("paper-social"))
    data.update(duration=50_000.0, output_dt=10.0, integrator=integrator)
    f = tmp_path / "long.json"
    f.write_text(json.dumps(data))
    out = tmp_path / "long.npz"
    argv = ["run", str(f), "--out", str(out), "--max-steps", str(10**12)]
    code, took, err = _interrupt_after_progress(argv, {})
    assert code == 130, err
    assert took < 2.0, f"took {took:.2f} s to stop"
    assert "interrupted: no output was written" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == [f]  # no npz, no temporary file


def test_kernel_calls_are_sized_for_a_prompt_ctrl_c() -> None:
    from formation_playground.engine import runs

    # one call covers at most WORK_PER_CALL UAV-steps, whatever n (at least one step)
    for n in (1, 5, 200, 5000, 20000, 10**6):
        steps = runs.steps_per_call(n)
        assert 1 <= steps <= runs.CHUNK
        assert steps * n <= max(runs.WORK_PER_CALL, n)
    work = runs.steps_per_call(5000, cost=3) * 5000 * 3  # a DOP853 step costs about 3 RK4 steps
    assert runs.WORK_PER_CALL - 3 * 5000 < work <= runs.WORK_PER_CALL


def test_an_overflow_the_checks_missed_is_a_divergence_not_a_nan_result() -> None:
    from formation_playground.errors import DivergenceError
    from formation_playground.results.result import _check_finite

    result = simulate(support.scenario(duration=1.0, output_dt=0.1))
    arrays = {k: v.copy() for k, v in result.arrays().items()}
    _check_finite(arrays)  # a good run passes
    arrays["torque"][7, 2, 1] = float("inf")
    with pytest.raises(DivergenceError) as info:
        _check_finite(arrays)
    assert info.value.t == pytest.approx(0.7) and info.value.uav == 2
    assert "UAV 3" in str(info.value) and "torque is not finite" in str(info.value)
