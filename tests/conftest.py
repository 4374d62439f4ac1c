"""Shared test set-up: ``support`` (independent helpers) is importable from every test, and
every test in a ``test_browser_*`` module is marked ``browser``."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test in a ``test_browser_*`` module drives chromium: mark it ``browser``."""
    for item in items:
        if item.path.name.startswith("test_browser_"):
            item.add_marker(pytest.mark.browser)
