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
from formation_playground import Scenario, Simulation, simulate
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


# ---- the work of a run with messages over links, counted before it runs -------------------------
def links_scenario(**changes: object) -> Scenario:
    """range-wander (5 UAVs, range-limited links at 20 Hz, method rk4) with ``changes`` to its
    top level and to its communication section (``rate``, ``delay``, ``messages``, ...)."""
    data = presets.load_preset("range-wander").model_dump(mode="json")
    for key in ("rate", "delay", "messages", "hold", "range"):
        if key in changes:
            data["communication"][key] = changes.pop(key)
    data.update(changes)
    return Scenario.model_validate(data)


def test_a_links_run_that_would_exhaust_memory_is_refused_at_once(tmp_path, capsys) -> None:
    # 9999.9 Hz over 1e5 s: two billion events; the run once grew to 23 GB before it was killed
    s = links_scenario(rate=9999.9, duration=1e5, output_dt=100.0)
    start = time.monotonic()
    with pytest.raises(OutputTooLargeError) as info:
        simulate(s)
    assert time.monotonic() - start < 5
    message = str(info.value)
    assert "message events" in message and "communication.rate" in message
    assert "--max-output-gb" in message
    f = tmp_path / "s.json"
    f.write_text(s.to_json())
    assert main(["run", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "communication.rate" in err and "internal error" not in err


def test_a_long_delay_at_a_high_rate_is_refused_for_its_inbox(tmp_path, capsys) -> None:
    # 10 s of delay at 1e4 Hz: 1e5 broadcasts on the air at once, each with every UAV's jet
    data = presets.load_preset("range-wander").model_dump(mode="json")
    data["uavs"] = data["uavs"] * 100  # 500 UAVs on a chain
    data["position_edges"] = [[i, i + 1] for i in range(len(data["uavs"]) - 1)]
    data["communication"].update(rate=1e4, delay=10.0)
    data.update(duration=0.001, output_dt=0.001)
    s = Scenario.model_validate(data)
    with pytest.raises(OutputTooLargeError) as info:
        simulate(s)
    assert "inbox" in str(info.value) and "communication.delay" in str(info.value)
    with pytest.raises(OutputTooLargeError):
        Simulation(s)  # the stepping API allocates the same inbox


def test_max_steps_counts_every_step_of_the_hybrid_integrator(tmp_path, capsys) -> None:
    from formation_playground.scenario.budget import count_steps

    # 2000 broadcasts in 2 s, each a breakpoint: ten times the 2 s / dt = 200 steps
    s = links_scenario(rate=1000.0, duration=2.0)
    steps = count_steps(s)
    assert steps >= 2000
    with pytest.raises(StepLimitError) as info:
        simulate(s, max_steps=steps - 1)
    assert "communication.rate" in str(info.value) and "--max-steps" in str(info.value)
    assert simulate(s, max_steps=steps).stats["steps"] == steps  # the count is exact
    f = tmp_path / "s.json"
    f.write_text(s.to_json())
    assert main(["run", str(f), "--quiet", "--max-steps", "1000"]) == 2
    assert "--max-steps" in capsys.readouterr().err


@pytest.mark.parametrize(
    "changes",
    [
        {"rate": 20.0, "duration": 3.0},
        {"rate": 333.0, "delay": 0.0123, "duration": 1.0, "output_dt": 0.07},
        {"rate": 7.0, "delay": 0.5, "duration": 2.0, "output_dt": 0.3},
        {"rate": None, "range": None, "messages": "position", "hold": "zero_order",
         "duration": 1.0, "output_dt": 0.03},
    ],
)  # fmt: skip
def test_the_step_count_is_the_hybrid_integrators_own(changes) -> None:
    from formation_playground.scenario.budget import cost, count_steps

    s = links_scenario(**changes)
    steps = count_steps(s)
    assert simulate(s).stats["steps"] == steps
    assert steps <= cost(s).steps  # the bound that decides whether to count exactly


def test_rk4_counts_its_steps_with_dt_reduced_to_divide_output_dt() -> None:
    # dt 0.02 s does not divide output_dt 0.03 s: the run takes steps of 0.015 s, 134 of them
    s = support.scenario(duration=2.0, output_dt=0.03, integrator={"method": "rk4", "dt": 0.02})
    assert simulate(s).stats["steps"] == 134
    with pytest.raises(StepLimitError):
        simulate(s, max_steps=120)


def test_the_memory_counted_is_what_the_run_allocates() -> None:
    import tracemalloc

    from formation_playground.engine import runs
    from formation_playground.maths import links
    from formation_playground.scenario.budget import (
        BREAKPOINT_BYTES,
        events,
        inbox_bytes,
        sample_times,
    )

    for changes in (
        {"rate": 1000.0, "delay": 0.0, "duration": 100.0, "output_dt": 1.0},
        {"rate": 1000.0, "delay": 0.0123, "duration": 100.0, "output_dt": 1.0},
        {"rate": 10.0, "delay": 0.05, "duration": 100.0, "output_dt": 0.001},
        {"rate": 100.0, "delay": 2.0, "duration": 100.0, "output_dt": 0.01},
    ):
        s = links_scenario(**changes)
        net = s.network()
        times = sample_times(s, s.duration)
        counted = events(s, net)
        tracemalloc.start()
        try:
            bp = runs.breakpoints(net, times)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert len(bp.times) <= counted.total
        assert counted.samples == len(times)
        assert 0.5 * BREAKPOINT_BYTES * counted.total < peak <= BREAKPOINT_BYTES * counted.total
        box = links.inbox(net, s.n)
        assert inbox_bytes(net, s.n) == sum(a.nbytes for a in box), changes


def test_a_sweep_records_a_point_with_too_many_events_as_failed(tmp_path, monkeypatch) -> None:
    # 20 MB: the results of each point fit, its 1e6 message events do not
    monkeypatch.setenv("FORMATION_PLAYGROUND_MAX_OUTPUT_GB", str(20e6 / 2**30))
    out = tmp_path / "sweep"
    argv = ["sweep", "--preset", "range-wander", "--rate", "20,5000", "--duration", "100",
            "--output-dt", "1", "--workers", "1", "--quiet", "--no-figures",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert "communication.rate" in rows[1]["failure_reason"]


def test_montecarlo_records_a_draw_with_too_many_events_as_failed(tmp_path, monkeypatch):
    monkeypatch.setenv("FORMATION_PLAYGROUND_MAX_OUTPUT_GB", str(20e6 / 2**30))
    f = tmp_path / "fast-links.json"
    f.write_text(links_scenario(rate=5000.0, duration=100.0, output_dt=1.0).to_json())
    out = tmp_path / "mc"
    argv = ["montecarlo", str(f), "-n", "2", "--workers", "1", "--quiet", "--no-figures",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "montecarlo.csv").open()))
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("communication.rate" in r["failure_reason"] for r in rows)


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
