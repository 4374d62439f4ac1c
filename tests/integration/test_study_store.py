"""The results file of a sweep or a Monte Carlo is untrusted input when a batch resumes: every
line is checked (UTF-8, JSON of its shape, its checksum, its scenario's fingerprint, the row's
types and ranges); a line that fails is reported on one line naming the file and the line,
moved to ``<file>.rejected`` and its task run again, never copied into the table; the good
rows are reused; a file that cannot be read at all is refused, naming it (exit 2)."""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from formation_playground import load_preset
from formation_playground.commands.cli import main
from formation_playground.study import montecarlo
from formation_playground.study.executors import InProcess
from formation_playground.study.grid import Grid
from formation_playground.study.store import ResultStore
from formation_playground.study.sweep import RESULTS_FILE, TABLE_FILE, run_sweep

GRID = Grid.parse({"alpha_beta": [0.5, 1, 2], "duration": 2, "output_dt": 0.1})


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[bytes], str]:
    """A sweep run once, whole: its results file's lines and its table."""
    out = tmp_path_factory.mktemp("clean")
    run_sweep(load_preset("paper-social"), GRID, out, InProcess(), progress=False)
    return (out / RESULTS_FILE).read_bytes().splitlines(keepends=True), (
        out / TABLE_FILE
    ).read_text()


def edit(line: bytes, change: Callable[[dict], None], sign: bool) -> bytes:
    """The line with ``change`` applied to its JSON; ``sign``: with the checksum recomputed
    (as an edit made knowingly would), else the old one."""
    from formation_playground.study.store import checksum

    entry = json.loads(line)
    change(entry)
    if sign:
        entry["sha256"] = checksum(entry["key"], entry["scenario"], entry["row"])
    return (json.dumps(entry, allow_nan=True) + "\n").encode()


def old_line(line: bytes) -> bytes:
    """The line as an older version wrote it: key and row, no fingerprint, no checksum."""
    entry = json.loads(line)
    return (json.dumps({"key": entry["key"], "row": entry["row"]}) + "\n").encode()


def set_row(**fields: object) -> Callable[[dict], None]:
    return lambda entry: entry["row"].update(fields)


def drop_row_field(name: str) -> Callable[[dict], None]:
    return lambda entry: entry["row"].pop(name)


CORRUPTIONS = {
    "not UTF-8": (lambda line: line[:30] + b"\xff\xfe" + line[32:], "not UTF-8"),
    "a list": (lambda line: b"[1, 2, 3]\n", "not a results line"),
    "a string": (lambda line: b'"row"\n', "not a results line"),
    "a row that is a list": (
        lambda line: edit(line, lambda e: e.update(row=[1, 2]), True),
        "wrong type",
    ),
    "a row missing a field": (
        lambda line: edit(line, drop_row_field("status"), True),
        "status: Field required",
    ),
    "an edited number": (
        lambda line: edit(line, set_row(social=0.123), False),
        "checksum does not match",
    ),
    "NaN, signed": (lambda line: edit(line, set_row(social=float("nan")), True), "social"),
    "a number as text, signed": (
        lambda line: edit(line, set_row(min_thrust="1.5"), True),
        "min_thrust",
    ),
    "a boolean for a number, signed": (
        lambda line: edit(line, set_row(max_error=True), True),
        "max_error",
    ),
    "an old line without checksum": (old_line, "no checksum"),
    "another scenario's row, signed": (
        lambda line: edit(line, lambda e: e.update(scenario="0" * 64), True),
        "another scenario",
    ),
}


def resume(out: Path, capsys) -> tuple[object, str]:
    sweep = run_sweep(load_preset("paper-social"), GRID, out, InProcess(), progress=False)
    return sweep, capsys.readouterr().err


@pytest.mark.parametrize("corruption", list(CORRUPTIONS), ids=list(CORRUPTIONS))
def test_a_bad_line_is_reported_set_aside_and_run_again(tmp_path, capsys, clean, corruption):
    lines, table = clean
    damage, reason = CORRUPTIONS[corruption]
    bad = damage(lines[1])
    (tmp_path / RESULTS_FILE).write_bytes(lines[0] + bad + lines[2])
    sweep, err = resume(tmp_path, capsys)
    assert sweep.report.reused == 2 and sweep.report.computed == 1  # the good rows are kept
    warning = [w for w in err.splitlines() if w.startswith("warning:")]
    assert len(warning) == 1, err
    assert str(tmp_path / RESULTS_FILE) in warning[0] and "line 2: " in warning[0]
    assert reason in warning[0], warning[0]
    assert (tmp_path / TABLE_FILE).read_text() == table  # recomputed, never copied
    assert (tmp_path / (RESULTS_FILE + ".rejected")).read_bytes() == bad  # nothing is lost
    again, err = resume(tmp_path, capsys)  # set aside once: the next resume trusts it all
    assert again.report.reused == 3 and "warning" not in err


def test_a_conflicting_second_row_for_one_key_sets_both_aside(tmp_path, capsys, clean):
    lines, table = clean
    other = edit(lines[0], set_row(formation_time=1.0, social=0.5), True)
    (tmp_path / RESULTS_FILE).write_bytes(b"".join(lines) + other)
    sweep, err = resume(tmp_path, capsys)
    assert sweep.report.computed == 1 and "line 1: " in err and "line 4: " in err
    assert (tmp_path / TABLE_FILE).read_text() == table
    # the same row twice is no conflict
    (tmp_path / RESULTS_FILE).write_bytes(b"".join(lines) + lines[0])
    sweep, err = resume(tmp_path, capsys)
    assert sweep.report.computed == 0 and "warning" not in err


def test_a_line_cut_short_by_a_kill_runs_again_and_the_table_is_the_same(tmp_path, capsys, clean):
    lines, table = clean
    (tmp_path / RESULTS_FILE).write_bytes(lines[0] + lines[1] + lines[2][:40])
    sweep, err = resume(tmp_path, capsys)
    assert sweep.report.reused == 2 and sweep.report.computed == 1
    assert "line 3: cut short" in err
    assert (tmp_path / TABLE_FILE).read_text() == table


def test_a_store_of_an_older_version_is_recomputed_whole_and_kept_aside(tmp_path, capsys, clean):
    lines, table = clean
    old = b"".join(old_line(x) for x in lines)
    (tmp_path / RESULTS_FILE).write_bytes(old)
    sweep, err = resume(tmp_path, capsys)
    assert sweep.report.computed == 3 and "3 line(s) not trusted" in err
    assert (tmp_path / TABLE_FILE).read_text() == table
    assert (tmp_path / (RESULTS_FILE + ".rejected")).read_bytes() == old


def test_the_cli_resumes_a_damaged_store_with_one_warning(tmp_path, capsys, clean):
    lines, _ = clean
    out = tmp_path / "sw"
    out.mkdir()
    (out / RESULTS_FILE).write_bytes(lines[0] + b"\xff\n" + lines[2])
    argv = ["sweep", "--preset", "paper-social", "--alpha-beta", "0.5,1,2", "--duration", "2",
            "--output-dt", "0.1", "--workers", "1", "--quiet", "--no-figures",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "internal error" not in captured.err
    assert f"warning: {out / RESULTS_FILE}: 1 line(s) not trusted" in captured.err
    assert "1 points run" in captured.out and "2 reused" in captured.out


def _within(argv: list[str], fifo: Path, seconds: float = 30) -> int:
    box: dict[str, int] = {}
    worker = threading.Thread(target=lambda: box.update(code=main(argv)), daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        with open(fifo, "w"):  # release the reader
            pass
        worker.join(30)
        pytest.fail(f"blocked on {fifo}")
    return box["code"]


def test_monte_carlo_names_its_store_and_refuses_one_it_cannot_read(tmp_path, capsys):
    argv = ["montecarlo", "--preset", "paper-social", "-n", "2", "--duration", "1",
            "--output-dt", "0.1", "--workers", "1", "--quiet", "--no-figures"]  # fmt: skip
    first = tmp_path / "mc"
    assert main([*argv, "--out", str(first)]) == 0
    store = first / montecarlo.RESULTS_FILE
    good = store.read_bytes().splitlines(keepends=True)
    store.write_bytes(good[0] + b"\x00\xff garbage\n")
    capsys.readouterr()
    assert main([*argv, "--out", str(first)]) == 0
    err = capsys.readouterr().err
    assert f"warning: {store}: 1 line(s) not trusted" in err and "line 2: not UTF-8" in err
    # a FIFO where the store should be: refused, named, without waiting on it
    second = tmp_path / "mc2"
    second.mkdir()
    os.mkfifo(second / montecarlo.RESULTS_FILE)
    assert _within([*argv, "--out", str(second)], second / montecarlo.RESULTS_FILE) == 2
    err = capsys.readouterr().err
    assert str(second / montecarlo.RESULTS_FILE) in err and "a FIFO" in err
    assert "internal error" not in err


def test_a_store_read_directly_keeps_what_it_trusts(tmp_path):
    path = tmp_path / "points.jsonl"
    warnings: list[str] = []
    store = ResultStore(path, warn=warnings.append)
    store.append("a", {"x": 1}, "f" * 64)
    store.append("b", {"x": 2}, "f" * 64)
    with path.open("ab") as fh:
        fh.write(b'{"key": "c", "row": {"x"')  # cut short
    again = ResultStore(path, warn=warnings.append)
    assert again.rows == {"a": {"x": 1}, "b": {"x": 2}} and again.rejected[0][0] == 3
    assert len(warnings) == 1 and again.fingerprints["a"] == "f" * 64
    assert ResultStore(path, warn=warnings.append).rows == again.rows and len(warnings) == 1


@pytest.mark.slow  # a real process, killed: the same property in-process is in the fast tier
def test_a_sweep_killed_and_resumed_gives_the_identical_table(tmp_path, capsys, clean):
    import signal
    import subprocess
    import sys
    import time

    _, table = clean
    out = tmp_path / "sw"
    argv = ["sweep", "--preset", "paper-social", "--alpha-beta", "0.5,1,2", "--duration", "2",
            "--output-dt", "0.1", "--workers", "1", "--quiet", "--no-figures",
            "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "formation_playground", *argv],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        store = out / RESULTS_FILE
        end = time.monotonic() + 240
        while time.monotonic() < end and proc.poll() is None:
            if store.exists() and store.read_bytes().count(b"\n") >= 1:
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert main(argv) == 0
    assert (out / TABLE_FILE).read_text() == table
