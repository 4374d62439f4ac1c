"""Which implementation of the closed loop runs: ``"numpy"`` or ``"numba"``.

- ``numpy``: controller.py and friends, vectorised over UAVs; the readable reference.
- ``numba``: kernel.py, the same mathematics compiled UAV by UAV, with whole runs (RKMK4 steps,
  DOP853 with dense output and the per-sample evaluations) inside compiled code. Every scenario
  option is supported; nothing falls back.

The default is ``numba`` when numba imports, else ``numpy``; the environment variable
``FORMATION_PLAYGROUND_BACKEND`` overrides it. In code::

    from formation_playground import backend
    with backend.use("numpy"):
        result = simulate(scenario)
    backend.set("numba")  # for the rest of the process

``simulate``, ``Simulation``, ``closed_loop.evaluate``, ``integrate.*`` and the scenario's
reference check consult :func:`current` at each call.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

Backend = Literal["numpy", "numba"]
BACKENDS: tuple[Backend, ...] = ("numpy", "numba")


def available() -> tuple[Backend, ...]:
    """The backends that can run here (numba needs the numba package)."""
    if importlib.util.find_spec("numba") is None:
        return ("numpy",)
    return BACKENDS


def _check(name: str) -> Backend:
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
    if name not in available():
        raise ValueError(f"backend {name!r} is not available here (is numba installed?)")
    return name  # type: ignore[return-value]


_current: Backend = _check(
    os.environ.get("FORMATION_PLAYGROUND_BACKEND")
    or ("numba" if "numba" in available() else "numpy")
)


def current() -> Backend:
    return _current


def fast() -> bool:
    """True when the compiled kernel is in use."""
    return _current == "numba"


def set(name: str) -> None:
    global _current
    _current = _check(name)


@contextmanager
def use(name: str) -> Iterator[Backend]:
    """Run the body with backend ``name``, then restore the previous one."""
    global _current
    previous, _current = _current, _check(name)
    try:
        yield _current
    finally:
        _current = previous
