"""Shared fixtures.

``backend``: the core's correctness tests that request it run once per closed-loop backend.
"""

from __future__ import annotations

import pytest

BACKENDS = ["numpy"]


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    return request.param
