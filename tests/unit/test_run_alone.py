"""support.RunAlone, the lock that lets a rate-measuring test run alone under pytest -n N:
an ``alone`` holder excludes every other test, and a waiting one is not starved."""

from __future__ import annotations

import threading
import time

import support


def _hold(lock: support.RunAlone, alone: bool, log: list, name: str, seconds: float) -> None:
    with lock.alone() if alone else lock.shared():
        log.append(("in", name, time.monotonic()))
        time.sleep(seconds)
        log.append(("out", name, time.monotonic()))


def _start(*args) -> threading.Thread:
    thread = threading.Thread(target=_hold, args=args)
    thread.start()
    return thread


def _spans(log: list) -> dict[str, tuple[float, float]]:
    start = {name: t for kind, name, t in log if kind == "in"}
    return {name: (start[name], t) for kind, name, t in log if kind == "out"}


def test_shared_holders_overlap_and_an_alone_one_waits_for_them(tmp_path) -> None:
    # each worker of pytest -n N is its own process; here each is a thread with its own lock
    log: list = []
    a, b = support.RunAlone(tmp_path, "gw0"), support.RunAlone(tmp_path, "gw1")
    first = [_start(a, False, log, "shared 1", 0.3), _start(b, False, log, "shared 2", 0.3)]
    time.sleep(0.1)
    alone = _start(support.RunAlone(tmp_path, "gw2"), True, log, "alone", 0.2)
    for t in (*first, alone):
        t.join()
    spans = _spans(log)
    s1, s2, solo = spans["shared 1"], spans["shared 2"], spans["alone"]
    assert s1[0] < s2[1] and s2[0] < s1[1]  # the two shared ones ran at once
    assert solo[0] >= max(s1[1], s2[1])  # the alone one only after both


def test_a_waiting_alone_test_goes_before_the_shared_tests_that_come_after(tmp_path) -> None:
    log: list = []
    a, b = support.RunAlone(tmp_path, "gw0"), support.RunAlone(tmp_path, "gw1")
    running = _start(a, False, log, "running", 0.3)
    time.sleep(0.1)
    alone = _start(b, True, log, "alone", 0.2)
    time.sleep(0.1)
    later = _start(support.RunAlone(tmp_path, "gw2"), False, log, "later", 0.05)
    for t in (running, alone, later):
        t.join()
    spans = _spans(log)
    assert spans["alone"][0] >= spans["running"][1]
    assert spans["later"][0] >= spans["alone"][1]  # it waited: the alone one was not starved
    assert not list(tmp_path.glob("waiting-*"))  # nothing left waiting
