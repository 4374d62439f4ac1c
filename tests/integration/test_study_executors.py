"""Local processes start safely from a process with other threads (a notebook with a playground
running, a test runner): from a fork server, not by forking that process."""

from __future__ import annotations

import multiprocessing
import threading

import support
from formation_playground.study import executors
from formation_playground.study.executors import LocalProcesses


def test_workers_are_forked_only_from_a_process_with_one_python_thread(monkeypatch):
    monkeypatch.setattr(executors, "other_python_threads", lambda: False)
    assert executors.pool_context() is multiprocessing.get_context()  # fork on Linux: at once
    monkeypatch.setattr(executors, "other_python_threads", lambda: True)
    assert executors.pool_context().get_start_method() == "forkserver"


def test_a_thread_started_with_the_thread_module_counts_as_another_thread():
    """pytest-xdist's workers run such a thread, which threading does not list: Python's fork
    warning counts it, and so must the choice."""
    import _thread

    release, started = threading.Event(), threading.Event()
    _thread.start_new_thread(lambda: (started.set(), release.wait(30)), ())
    try:
        assert started.wait(10)
        assert executors.other_python_threads()
    finally:
        release.set()


def test_a_lock_another_thread_holds_is_not_held_in_the_workers():
    """A fork copies a lock another thread holds, held, and nothing in the child will ever
    release it (checked: without the fork server every task waits its 5 s and fails)."""
    release, holding = threading.Event(), threading.Event()

    def hold() -> None:
        with support.HELD:
            holding.set()
            release.wait(60)

    holder = threading.Thread(target=hold, daemon=True)
    holder.start()
    try:
        assert holding.wait(10)
        got = list(LocalProcesses(2).imap_unordered(support.takes_the_held_lock, range(4)))
    finally:
        release.set()
        holder.join(10)
    assert got == [True] * 4


def test_the_fork_server_loads_the_compiled_maths_once_for_its_workers():
    """The fork server imports FORK_SERVER_PRELOAD (and ignores an ImportError in it): that
    module must import, and load the compiled maths from the cache, so that the workers
    forked from it do not each load it again."""
    import subprocess
    import sys

    from formation_playground.warm_up import warm_up

    warm_up()  # the cache is warm (loaded, or compiled once)
    probe = (
        f"import {executors.FORK_SERVER_PRELOAD[0]}\n"
        "from formation_playground.engine import execution\n"
        "print([f.__name__ for f in execution.COMPILED if not f.signatures])\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, check=True)  # fmt: skip
    assert done.stdout.strip() == "[]"  # every entry point loaded
