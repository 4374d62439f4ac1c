"""`formation-playground serve` as a user starts it: the URL with the real port, warnings."""

from __future__ import annotations

import os
import time
import uuid

import pytest

import support
from formation_playground.commands.cli import main
from support import serve_cli as serve


@pytest.mark.slow  # a real serve process (the fast tier keeps the plain one)
def test_serve_prints_url_and_warns_when_exposed() -> None:
    out = serve("--preset", "paper-nonsocial", "--port", "0", "--host", "0.0.0.0",
                until=("serving", "secret token"))  # fmt: skip
    assert "serving 'paper-nonsocial' at http://localhost:" in out
    assert "/?token=" in out and "secret token" in out
    # the only URL printed is the one that works: viser's banner (the bare URL) is swallowed
    assert out.count("http://") == 1 and "ws://" not in out


@pytest.mark.slow  # a real serve process (the fast tier keeps the plain one)
def test_serve_no_token_is_an_explicit_choice_with_a_warning() -> None:
    out = serve("--port", "0", "--host", "0.0.0.0", "--no-token",
                until=("serving", "no authentication"))  # fmt: skip
    assert "no authentication" in out and "--no-token" in out
    assert "?token=" not in out


@pytest.mark.slow  # a real serve process (the fast tier keeps the plain one)
def test_serve_freezes_its_long_lived_objects_once_it_serves(tmp_path) -> None:
    """Full garbage collections walked some 130 000 long-lived objects with the GIL held and
    delayed a slider tick by up to 170 ms: serve freezes them once its
    playground is built. A sitecustomize in the child reports each gc.freeze() call."""
    (tmp_path / "sitecustomize.py").write_text(
        "import gc\n_freeze = gc.freeze\n"
        "def freeze():\n    print('gc.freeze called', flush=True)\n    _freeze()\n"
        "gc.freeze = freeze\n"
    )
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p)
    out = serve("--port", "0", until=("gc.freeze called",), timeout=60,
                env={"PYTHONPATH": path})  # fmt: skip
    assert out.count("gc.freeze called") == 1
    assert out.index("serving 'paper-social'") < out.index("gc.freeze called")


@pytest.mark.slow  # a real serve process (the fast tier keeps the plain one)
def test_serve_fails_fast_on_an_address_it_cannot_bind(tmp_path) -> None:
    """It says why and exits, and leaves nothing behind: from an empty numba cache its two
    compiling children would go on for about 20 s; they stop with it."""
    tag = f"FORMATION_PLAYGROUND_TEST_{uuid.uuid4().hex}"
    start = time.monotonic()
    out = serve("--port", "0", "--host", "192.0.2.1", until=("error",), timeout=60,
                env={"NUMBA_CACHE_DIR": str(tmp_path / "cache"), tag: "1"})  # fmt: skip
    assert "error: cannot listen on 192.0.2.1" in out
    assert time.monotonic() - start < 30  # it used to hang with no message
    support.wait_until(lambda: not support.processes_with(tag), "no compiling child left", 10)


# The refusals come before any server or compile starts: the same main, in this process.
def test_serve_rejects_a_bad_scenario_file(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x", "uavs": []}')
    assert main(["serve", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "error" in err and "uavs" in err


@pytest.mark.parametrize("dt", ["0", "1"])
def test_serve_rejects_a_bad_dt(dt: str, capsys) -> None:
    assert main(["serve", "--dt", dt]) == 2
    assert "--dt" in capsys.readouterr().err


def test_serve_workers_is_refused_with_shared_and_out_of_range(capsys) -> None:
    assert main(["serve", "--workers", "2", "--shared"]) == 2
    assert "--shared runs one simulation for every tab" in capsys.readouterr().err
    assert main(["serve", "--workers", "0"]) == 2
    assert "argument --workers: '0' is outside [1, 64]" in capsys.readouterr().err


def test_serve_workers_fails_fast_on_an_address_it_cannot_bind(capsys) -> None:
    start = time.monotonic()
    assert main(["serve", "--workers", "2", "--host", "192.0.2.1", "--port", "0"]) == 2
    assert "error: cannot listen on 192.0.2.1" in capsys.readouterr().err
    assert time.monotonic() - start < 10  # before any worker starts
