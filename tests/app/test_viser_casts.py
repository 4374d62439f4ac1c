"""app/viser_casts.py: the patched cast equals viser's own on every property hint viser has."""

from __future__ import annotations

import inspect
from typing import get_type_hints

import numpy as np
import pytest
import viser._messages as messages

from formation_playground.app import viser_casts

#: Every (props class, property, hint) viser 1.1.1 declares for its scene nodes and controls.
HINTS = sorted(
    {
        (cls.__name__, name, hint)
        for _, cls in inspect.getmembers(messages, inspect.isclass)
        if cls.__name__.endswith("Props")
        for name, hint in get_type_hints(cls).items()
    },
    key=repr,
)
VALUES = [
    np.arange(6.0).reshape(2, 3), np.arange(6, dtype=np.float32), [[1, 2, 3], [4, 5, 6]],
    (np.zeros(3), np.ones(3)), ((1.0, 2.0), (3.0, 4.0)), (255, 0, 10), "text", 3.5, None,
    np.array([[0.5, 0.2, 1.0]]), (np.arange(3.0),) * 4, True,
]  # fmt: skip


class Viser:
    """A handle as viser's cast sees it (it recurses through ``self``)."""

    _cast_value_recursive = viser_casts.ORIGINAL


def same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
            and a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        )  # fmt: skip
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_viser_declares_the_hints_the_playground_casts() -> None:
    names = {(c, n) for c, n, _ in HINTS}
    assert ("GuiUplotProps", "data") in names and ("LineSegmentsProps", "points") in names
    assert len(HINTS) > 100


@pytest.mark.parametrize("value", VALUES, ids=lambda v: type(v).__name__)
def test_the_cast_equals_viser_s_for_every_hint(value: object) -> None:
    for cls, name, hint in HINTS:
        try:
            expected = viser_casts.ORIGINAL(Viser(), hint, value, name)
        except Exception as exc:  # viser refuses it: so must the patch, the same way
            with pytest.raises(type(exc)):
                viser_casts.cast_value_recursive(None, hint, value, name)
            continue
        got = viser_casts.cast_value_recursive(None, hint, value, name)
        assert same(got, expected), (cls, name, hint)
