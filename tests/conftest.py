"""Shared test set-up: ``support`` (independent helpers) is importable from every test; every
test in a ``test_browser_*`` module is marked ``browser``; under pytest -n N a test marked
``alone`` (it measures rates) runs while no other test does (support.RunAlone)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

import support


def pytest_configure(config: pytest.Config) -> None:
    """Under -n N a worker gets its tests one at a time (xdist's ``--maxschedchunk=1``, unless
    given): the long ones come first (below), so they spread over the workers."""
    if getattr(config.option, "maxschedchunk", 0) is None:
        config.option.maxschedchunk = 1


def pytest_sessionstart(session: pytest.Session) -> None:
    """Under -n N, compile the maths (or load numba's cache: about a second) once in the
    controller before the workers start, rather than in every worker at once, while the
    first tests (the long browser ones) wait for it."""
    config = session.config
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        from formation_playground.warm_up import warm_up

        warm_up()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test in a ``test_browser_*`` module drives chromium: mark it ``browser``. Then the
    order, for pytest -n N (which hands out one test at a time): the long ones (browser, slow)
    first, so that they spread over the workers instead of ending the run on one; the
    ``alone`` ones last, when the other workers run short tests that soon let them in (and
    the compiled maths is in numba's cache)."""
    for item in items:
        if item.path.name.startswith("test_browser_"):
            item.add_marker(pytest.mark.browser)

    def rank(item: pytest.Item) -> int:
        if item.get_closest_marker("alone"):
            return 2
        return 0 if item.get_closest_marker("browser") or item.get_closest_marker("slow") else 1

    items.sort(key=rank)  # stable: the file order within each rank


@pytest.fixture(scope="session")
def _run_alone(tmp_path_factory: pytest.TempPathFactory) -> support.RunAlone | None:
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None:  # one process: every test runs alone anyway
        return None
    # the workers' temporary folders share a parent, one per run (pytest prunes old ones)
    return support.RunAlone(tmp_path_factory.getbasetemp().parent / "run-alone", worker)


@pytest.fixture(autouse=True)
def _alone_or_shared(
    request: pytest.FixtureRequest, _run_alone: support.RunAlone | None
) -> Iterator[None]:
    lock = _run_alone
    if lock is None:
        yield
        return
    marked = request.node.get_closest_marker("alone") is not None
    with lock.alone() if marked else lock.shared():
        yield
