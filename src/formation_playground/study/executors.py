"""Where the tasks of a batch run: in this process, on local processes, or on Dask.

Every executor has one method, ``imap_unordered(fn, args)``, which yields ``fn(arg)`` for each
argument as soon as it finishes, in completion order. ``fn`` must be a picklable top-level
function and each argument picklable (plain data): the same task then runs unchanged in a
child process or on a remote Dask worker. Results are keyed by the caller, so the completion
order never shows in a table.
"""

from __future__ import annotations

import _thread
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing.context import BaseContext
from typing import Any, Protocol

#: What the fork server imports once, before it forks the workers.
FORK_SERVER_PRELOAD = ["formation_playground.study.fork_server"]


class Executor(Protocol):
    """Runs ``fn`` over ``args`` and yields the results as they complete."""

    description: str

    def imap_unordered(self, fn: Callable[[Any], Any], args: Iterable[Any]) -> Iterator[Any]: ...

    def close(self) -> None:
        """Let go of what it holds (a cluster connection); the results are all in."""


class InProcess:
    """Runs tasks one after another in this process: for debugging and for --workers 1."""

    description = "in this process"

    def imap_unordered(self, fn: Callable[[Any], Any], args: Iterable[Any]) -> Iterator[Any]:
        for arg in args:
            yield fn(arg)

    def close(self) -> None:
        pass


def other_python_threads() -> bool:
    """Whether a thread besides this one runs Python code here: a ``threading`` thread, or one
    started with ``_thread`` directly (as pytest-xdist's execnet does), which ``threading``
    does not list but Python's fork warning counts (``_thread._count()``)."""
    return threading.active_count() > 1 or _thread._count() > 0


def pool_context() -> BaseContext:
    """How the workers start: forked where this process runs one Python thread (the CLI, a
    script: they start at once), from a fork server where it runs more (a notebook with a
    playground running, a test runner). A fork copies only the thread that forks: a lock
    another thread held then stays held in the child for ever (Python 3.12+ warns of it, by
    the same count), and so does the state of a first start's compile, whose thread is not
    copied. The fork server is a fresh, single-threaded process that imports the tasks'
    modules and loads the compiled maths once (study.fork_server), then forks each worker.
    (Native threads, such as OpenBLAS's, take no Python lock, and the libraries fork-proof
    their own.)"""
    if not other_python_threads() or "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context()
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(FORK_SERVER_PRELOAD)
    return context


def _ignore_ctrl_c() -> None:
    """A worker leaves Ctrl-C to the parent (the terminal sends it to both): no traceback of
    its own, and the parent stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalProcesses:
    """A ``ProcessPoolExecutor`` of ``workers`` processes (default: the CPU count), started as
    :func:`pool_context` says.

    At most ``2 * workers`` tasks are queued at a time, so a 10 000-task batch neither holds
    10 000 pickled arguments in memory nor loses much work to cancellation when interrupted.
    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = workers or os.cpu_count() or 1
        self.description = f"{self.workers} local processes"

    def imap_unordered(self, fn: Callable[[Any], Any], args: Iterable[Any]) -> Iterator[Any]:
        pending: set[Future[Any]] = set()
        todo = iter(args)
        before = set(multiprocessing.active_children())
        pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=pool_context(), initializer=_ignore_ctrl_c
        )
        try:
            for arg in todo:
                pending.add(pool.submit(fn, arg))
                if len(pending) >= 2 * self.workers:
                    break
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    # Top up the queue before yielding, so workers stay busy while the caller
                    # writes the result.
                    for arg in todo:
                        pending.add(pool.submit(fn, arg))
                        break
                    yield future.result()
        except KeyboardInterrupt:
            # Ctrl-C: the runs in progress are lost anyway (a batch resumes from its store);
            # the workers stop now, not when their run ends.
            for process in set(multiprocessing.active_children()) - before:
                process.terminate()
            raise
        finally:
            # On an interruption (an exception or the generator being closed) drop the queued
            # tasks instead of running them to the end.
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        pass  # each run's pool ends with it


#: How long to wait for a Dask scheduler before giving up with a clear error.
CONNECT_TIMEOUT = "20s"


class Dask:
    """An existing Dask distributed cluster, reached through its scheduler address.

    The workers need formation-playground installed (the same version as here). Tasks are
    submitted with ``pure=False`` so that Dask never merges two tasks with equal arguments.
    """

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the installation
            raise RuntimeError(
                "--scheduler needs the 'distributed' package: "
                "pip install 'formation-playground[cluster]'"
            ) from exc
        try:
            self.client = Client(address, timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise RuntimeError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
        workers = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {address} ({workers} workers)"

    def imap_unordered(self, fn: Callable[[Any], Any], args: Iterable[Any]) -> Iterator[Any]:
        from distributed import as_completed

        futures = self.client.map(fn, list(args), pure=False)
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self.client.close()


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """Dask when a scheduler address is given; otherwise local processes (1 worker: in-process)."""
    if scheduler:
        return Dask(scheduler)
    if workers == 1:
        return InProcess()
    return LocalProcesses(workers)
