"""A run that stalls (returns nothing) becomes a recorded 'timeout', and a longer limit
redoes it on resume."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from formation_playground import load_preset
from formation_playground.study import outcome
from formation_playground.study.batch import Task, run_batch
from formation_playground.study.executors import InProcess
from formation_playground.study.store import ResultStore, Row


def test_call_with_timeout() -> None:
    release = threading.Event()
    start = time.perf_counter()
    with pytest.raises(outcome.RunTimeoutError, match=r"no result after 0\.2 s"):
        outcome._call_with_timeout(lambda: release.wait(30), 0.2)  # type: ignore[arg-type,return-value]
    assert time.perf_counter() - start < 10
    release.set()
    assert outcome._call_with_timeout(lambda: 42, 5.0) == 42  # type: ignore[arg-type,return-value]
    with pytest.raises(ZeroDivisionError):
        outcome._call_with_timeout(lambda: 1 / 0, 5.0)  # type: ignore[arg-type,return-value]


def test_stalled_run_is_a_timeout_row(monkeypatch: pytest.MonkeyPatch) -> None:
    release = threading.Event()
    monkeypatch.setattr(outcome, "simulate", lambda scenario, **kwargs: release.wait(30))
    row = outcome.simulate_row(load_preset("paper-social"), timeout=0.2)
    release.set()
    assert row["status"] == "timeout" and row["timeout"] == 0.2
    assert row["thrust_positive"] is None and "0.2 s" in row["failure_reason"]


def fake_task(arg: tuple[int, float]) -> Row:
    index, limit = arg
    return {"status": "timeout", "timeout": limit} if index == 0 else {"status": "ok"}


def test_longer_timeout_redoes_timed_out_rows_only(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "r.jsonl")
    tasks = [Task("a", (0, 1.0)), Task("b", (1, 1.0))]
    first = run_batch(tasks, fake_task, store, InProcess(), progress=False, timeout=1.0)
    assert first.computed == 2
    same = run_batch(tasks, fake_task, store, InProcess(), progress=False, timeout=1.0)
    assert same.computed == 0  # a timeout under the same limit is a result
    tasks = [Task("a", (0, 5.0)), Task("b", (1, 5.0))]
    longer = run_batch(tasks, fake_task, store, InProcess(), progress=False, timeout=5.0)
    assert longer.computed == 1 and longer.rows["a"]["timeout"] == 5.0
