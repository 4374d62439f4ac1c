"""Run keyed tasks through an executor into a results store, skipping the finished ones.

This is the one loop behind the sweep and the Monte Carlo: the task list is computed up front
(each task a stable key and a picklable argument), the store says which keys are done, the rest
go to the executor, and each row is appended to the store the moment it arrives. Rerunning the
same batch after an interruption therefore redoes nothing that finished.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..progress import Progress
from .executors import Executor
from .store import ResultStore, Row


@dataclass(frozen=True)
class Task:
    key: str
    arg: Any
    #: The fingerprint of what the row is computed from (store.fingerprint), kept with it: a
    #: stored row whose fingerprint is not its task's is not reused.
    fingerprint: str = ""


@dataclass(frozen=True)
class BatchReport:
    rows: dict[str, Row]  # key -> row, for every task of the batch
    computed: int  # tasks run this time
    reused: int  # tasks found finished in the store
    seconds: float


def _finished(row: Row | None, timeout: float | None) -> bool:
    if row is None:
        return False
    if row.get("status") != "timeout":
        return True
    return timeout is not None and timeout <= row.get("timeout", 0.0)


def _keyed(fn: Callable[[Any], Row], task: Task) -> tuple[str, Row]:
    return task.key, fn(task.arg)


def run_batch(
    tasks: Sequence[Task],
    fn: Callable[[Any], Row],
    store: ResultStore,
    executor: Executor,
    label: str = "batch",
    unit: str = "points",
    progress: bool = True,
    on_row: Callable[[str, Row], None] | None = None,
    timeout: float | None = None,
) -> BatchReport:
    """Run every task whose key is not in ``store``; ``fn`` must be a top-level function.

    A stored row with ``status = "timeout"`` counts as finished unless ``timeout`` (the wall
    limit of this batch) is larger than the one it ran with: then it runs again. A stored row
    whose fingerprint is not its task's is set aside (store.ResultStore.set_aside) and runs
    again.

    ``on_row(key, row)`` is called after each row is safely stored (a hook for callers and
    tests; an exception from it stops the batch, like an interruption would).
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("two tasks of a batch have the same key")
    for t in tasks:
        stored = store.fingerprints.get(t.key)
        if stored is not None and stored != t.fingerprint:
            store.reject(t.key, f"key {t.key} was computed for another scenario")
    store.set_aside()
    fingerprints = {t.key: t.fingerprint for t in tasks}
    todo = [t for t in tasks if not _finished(store.rows.get(t.key), timeout)]
    reused = len(tasks) - len(todo)
    start = time.perf_counter()
    bar = None
    if progress and todo:
        note = f" ({reused} already done)" if reused else ""
        bar = Progress(len(todo), f"{label}{note}", unit=unit)
        bar(0)
    done = 0
    for key, row in executor.imap_unordered(functools.partial(_keyed, fn), todo):
        store.append(key, row, fingerprints[key])
        done += 1
        if bar is not None:
            bar(done)
        if on_row is not None:
            on_row(key, row)
    return BatchReport(
        rows={k: store.rows[k] for k in keys},
        computed=done,
        reused=reused,
        seconds=time.perf_counter() - start,
    )
