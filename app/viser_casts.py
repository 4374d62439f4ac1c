"""Viser's property casts without rebuilding type hints on every call (patches viser 1.1.1).

Every property assignment on a viser handle (a plot's data, a status line, a slider's value)
goes through ``AssignablePropsBase._cast_value_recursive``, which compares the property's type
hint with ``npt.NDArray[np.float16]``, ``[np.float32]``, ``[np.float64]`` and ``[np.uint8]``,
building each of those generic aliases anew, recursively for every element of a tuple. For the
playground's plots (three charts, tuples of up to eleven arrays, a few times a second per tab)
that was most of an update's cost: at 40 tabs, a quarter of the server's time
(benchmarks/classroom_load.py --profile). :func:`install` replaces it with the same checks in
the same order against aliases built once; tests/app/test_viser_casts.py holds it equal to
viser's own on every property hint viser declares.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from viser import _assignable_props_api
from viser._assignable_props_api import colors_to_uint8

_F16, _F32, _F64, _U8 = (npt.NDArray[t] for t in (np.float16, np.float32, np.float64, np.uint8))
#: viser's own method, kept for the equivalence test.
ORIGINAL = _assignable_props_api.AssignablePropsBase._cast_value_recursive


def cast_value_recursive(self: Any, hint: Any, value: Any, prop_name: str) -> Any:
    """``_cast_value_recursive`` of viser 1.1.1, step for step."""
    if hint == _F16:
        return np.asarray(value).astype(np.float16)
    elif hint == _F32:
        return np.asarray(value).astype(np.float32)
    elif hint == _F64:
        return np.asarray(value).astype(np.float64)
    elif hint == _U8 and "color" in prop_name:
        return colors_to_uint8(value)
    if isinstance(value, np.ndarray):
        return value
    if (
        isinstance(value, tuple)
        and getattr(hint, "__origin__", None) is tuple
        and len(getattr(hint, "__args__", ())) == 2
        and hint.__args__[1] is ...
    ):
        element = hint.__args__[0]
        return tuple(cast_value_recursive(self, element, item, prop_name) for item in value)
    return value


def install() -> None:
    """Use :func:`cast_value_recursive` for every viser handle (once per process is enough)."""
    _assignable_props_api.AssignablePropsBase._cast_value_recursive = cast_value_recursive  # type: ignore[method-assign]
