"""`formation-playground serve` as a user starts it: the URL with the real port, warnings."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest


def serve(*args: str, until: tuple[str, ...], timeout: float = 90.0) -> str:
    """Run the command until every string in ``until`` was printed (or it exits)."""
    cmd = [sys.executable, "-m", "formation_playground.cli", "serve", *args]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end and proc.poll() is None:
            if all(u in "".join(lines) for u in until):
                break
            time.sleep(0.1)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        reader.join(timeout=10)
    return "".join(lines)


def test_serve_prints_url_and_warns_when_exposed() -> None:
    out = serve("--preset", "paper-nonsocial", "--port", "0", "--host", "0.0.0.0",
                until=("serving", "secret token"))  # fmt: skip
    assert "serving 'paper-nonsocial' at http://localhost:" in out
    assert "/?token=" in out and "secret token" in out


def test_serve_no_token_is_an_explicit_choice_with_a_warning() -> None:
    out = serve("--port", "0", "--host", "0.0.0.0", "--no-token",
                until=("serving", "no authentication"))  # fmt: skip
    assert "no authentication" in out and "--no-token" in out
    assert "?token=" not in out


def test_serve_fails_fast_on_an_address_it_cannot_bind() -> None:
    start = time.monotonic()
    out = serve("--port", "0", "--host", "192.0.2.1", until=("error",), timeout=60)
    assert "error: cannot listen on 192.0.2.1" in out
    assert time.monotonic() - start < 30  # it used to hang with no message


def test_serve_rejects_a_bad_scenario_file(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x", "uavs": []}')
    out = serve(str(bad), until=("uavs",))
    assert "error" in out and "uavs" in out


@pytest.mark.parametrize("dt", ["0", "1"])
def test_serve_rejects_a_bad_dt(dt: str) -> None:
    assert "--dt" in serve("--dt", dt, until=("error",))
