"""Ctrl-C is clean in every command, at any moment: exit 130, one line saying so, no traceback,
no abort, no half file. As a terminal does it: SIGINT to the command's whole process group
(its worker processes and compiling children too), at several delays: while the command's
modules import (numba's, scipy's: most of a command's first second), while it sets up, while it
runs, and during a first compile. (The first delay is past the interpreter's own start-up,
which is Python's, not the command's: on a loaded machine it can take a few tenths of a
second.)"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import support

pytestmark = pytest.mark.slow
EXAMPLES = support.EXAMPLES


def interrupt(
    args: list[str],
    delay: float | None,
    tmp: Path,
    env: dict[str, str] | None = None,
    after: str | None = None,
) -> tuple[int, str, str]:
    """Run the CLI, SIGINT its process group after ``delay`` s (or ``delay`` s after a line
    containing ``after`` appears on stdout), return (exit code, stdout, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "formation_playground", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp,
        env={**os.environ, **(env or {})}, start_new_session=True,
        # as from a terminal: a suite started in the background has SIGINT ignored, and
        # Python then keeps ignoring it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    seen = ""
    if after is not None:
        assert proc.stdout is not None
        deadline = time.monotonic() + 120
        while after not in seen and time.monotonic() < deadline:
            seen += proc.stdout.readline()
    time.sleep(delay or 0.0)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f"{args}: still running 60 s after Ctrl-C\n{err[-2000:]}") from None
    return proc.returncode, seen + out, err


def assert_clean(code: int, err: str, what: str) -> None:
    assert code == 130, f"{what}: exit {code}\n{err[-3000:]}"
    assert "Traceback" not in err and "FATAL" not in err, f"{what}:\n{err[-3000:]}"
    said = [line for line in err.splitlines() if re.match(r"^interrupted", line)]
    assert len(said) == 1, f"{what}: {said}\n{err[-3000:]}"


DELAYS = [0.8, 1.5, 3.0]


@pytest.mark.parametrize("delay", DELAYS)
def test_run(tmp_path: Path, delay: float) -> None:
    code, _, err = interrupt(
        ["run", "--preset", "paper-social", "--duration", "1000", "--method", "rk4", "--out",
         "run.npz"], delay, tmp_path,
    )  # fmt: skip
    assert_clean(code, err, f"run at {delay} s")
    assert not list(tmp_path.glob("*.npz*")), "no file, whole or half"


@pytest.mark.parametrize("delay", [0.8, 1.0, 2.5])
def test_check(tmp_path: Path, delay: float) -> None:
    # long runs, so that every delay lands while they run (the examples take a fraction of a
    # second each)
    files = []
    for k, name in enumerate(["paper-social", "paper-nonsocial"] * 2):
        data = json.loads((EXAMPLES / f"{name}.json").read_text())
        data["duration"] = 2000.0
        (tmp_path / f"{k}-{name}.json").write_text(json.dumps(data))
        files.append(str(tmp_path / f"{k}-{name}.json"))
    code, _, err = interrupt(["check", *files, "--junit", "checks.xml"], delay, tmp_path)
    assert_clean(code, err, f"check at {delay} s")
    assert not (tmp_path / "checks.xml").exists()


@pytest.mark.parametrize("delay", [0.8, 1.5, 5.0])
def test_sweep_on_local_processes(tmp_path: Path, delay: float) -> None:
    code, _, err = interrupt(
        ["sweep", "--preset", "paper-social", "--alpha-beta", "0.3,1,3,10", "--duration", "2000",
         "--out", "sweep", "--workers", "2"], delay, tmp_path,
    )  # fmt: skip
    assert_clean(code, err, f"sweep at {delay} s")


@pytest.mark.parametrize("delay", [0.8, 1.5, 5.0])
def test_montecarlo(tmp_path: Path, delay: float) -> None:
    code, _, err = interrupt(
        ["montecarlo", "--preset", "paper-social", "-n", "4000", "--seed", "1", "--out", "mc",
         "--workers", "2"], delay, tmp_path,
    )  # fmt: skip
    assert_clean(code, err, f"montecarlo at {delay} s")


# the links figure runs for some ten seconds: the later delay lands in its runs
@pytest.mark.parametrize(("delay", "which"), [(0.8, "paper"), (2.0, "links")])
def test_figure(tmp_path: Path, delay: float, which: str) -> None:
    code, _, err = interrupt(["figure", which, "--out", "figs"], delay, tmp_path)
    assert_clean(code, err, f"figure {which} at {delay} s")
    assert not list(tmp_path.glob("figs/*.png")), "no figure, whole or half"


@pytest.mark.parametrize("delay", [0.8, 1.0])
def test_serve_while_it_starts(tmp_path: Path, delay: float) -> None:
    code, _, err = interrupt(["serve", "--port", "0"], delay, tmp_path)
    assert_clean(code, err, f"serve at {delay} s")


@pytest.mark.parametrize("delay", [0.0, 1.0, 3.0])
def test_serve_once_its_url_is_printed(tmp_path: Path, delay: float) -> None:
    code, out, err = interrupt(["serve", "--port", "0"], delay, tmp_path, after="serving")
    assert "serving" in out
    assert_clean(code, err, f"serve {delay} s after its URL")


def test_serve_with_workers(tmp_path: Path) -> None:
    code, out, err = interrupt(
        ["serve", "--port", "0", "--workers", "2"], 1.0, tmp_path, after="serving"
    )
    assert "serving" in out
    assert_clean(code, err, "serve --workers 2")


def test_during_the_first_compile(tmp_path: Path) -> None:
    """From an empty numba cache the run compiles the maths first (tens of seconds)."""
    cache = tmp_path / "numba-cache"
    code, _, err = interrupt(
        ["run", "--preset", "paper-social", "--out", "run.npz"], 5.0, tmp_path,
        env={"NUMBA_CACHE_DIR": str(cache)},
    )  # fmt: skip
    assert_clean(code, err, "run during its first compile")
    assert not list(tmp_path.glob("*.npz*"))


def test_a_caught_interrupt_from_exec_of_a_string_still_exits_130(tmp_path: Path) -> None:
    """CPython (3.11 and 3.13 here) takes a KeyboardInterrupt that left ``exec`` of a string
    (dataclasses build their methods so, while a module imports) for one never caught, and
    after its shutdown ends a ``python -m`` process by SIGINT: the console command's exit
    status has to stand over that."""
    (tmp_path / "caught.py").write_text(
        "import atexit, sys\n"
        "from formation_playground.commands import cli\n"
        "atexit.register(cli._exit_status_stands)\n"
        "try:\n"
        "    exec('raise KeyboardInterrupt')\n"
        "except KeyboardInterrupt:\n"
        "    cli._exit_status.append(130)\n"
        "sys.exit(130)\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "caught"], cwd=tmp_path, timeout=60,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    assert done.returncode == 130
