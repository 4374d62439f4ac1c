"""Shared fixtures.

``backend``: the core's correctness tests that request it run once per closed-loop backend,
with that backend active (``formation_playground.backend.use``) for the whole test: ``simulate``,
``Simulation``, ``closed_loop.evaluate`` and ``integrate`` then run on it. Tests that do not
request it run on the default backend (numba when installed).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from formation_playground import backend as backends

BACKENDS = list(backends.available())


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> Iterator[str]:
    with backends.use(request.param):
        yield request.param


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test in a ``test_browser_*`` module drives chromium: mark it ``browser``."""
    for item in items:
        if item.path.name.startswith("test_browser_"):
            item.add_marker(pytest.mark.browser)
