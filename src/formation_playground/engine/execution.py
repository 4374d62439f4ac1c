"""Which execution runs the maths: numba's compiled code, or the same functions as plain Python.

The maths (``maths/``) is compiled by numba on first use and cached on disk. Until then it can
run as plain Python (``maths.compiler.plain_python``): the same functions, the same
operations, slower. ``warm_up.compile_in_background`` makes a process use the plain execution
while a child process compiles and caches the maths, then load it: the playground moves at once
after a fresh install. :func:`kernels` says which entry points to call now.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

from ..maths import closed_loop, dop853, hybrid, reference, rkmk4
from ..maths.compiler import MODULES, plain_python


class Kernels(NamedTuple):
    """The entry points into the maths, compiled or plain."""

    evaluate_into: Callable[..., Any]
    references: Callable[..., Any]
    reference_extrema: Callable[..., Any]
    rkmk4_advance: Callable[..., Any]
    rkmk4_run: Callable[..., Any]
    dop853_run: Callable[..., Any]
    hybrid_run: Callable[..., Any]
    hybrid_start_observer: Callable[..., Any]
    hybrid_evaluate: Callable[..., Any]


COMPILED = Kernels(
    closed_loop.evaluate_into,
    reference.references,
    reference.reference_extrema,
    rkmk4.advance,
    rkmk4.run,
    dop853.run,
    hybrid.run,
    hybrid.start_observer,
    hybrid.evaluate_now,
)


@functools.cache
def plain() -> Kernels:
    """The same entry points executed as plain Python (no compile)."""
    modules = [sys.modules[f"{closed_loop.__package__}.{name}"] for name in MODULES]
    return plain_entry_points(plain_python(modules))


def plain_entry_points(f: dict[str, Callable[..., Any]]) -> Kernels:
    """The entry points among compiler.plain_python's functions ``f``."""
    return Kernels(
        f["closed_loop.evaluate_into"],
        f["reference.references"],
        f["reference.reference_extrema"],
        f["rkmk4.advance"],
        f["rkmk4.run"],
        f["dop853.run"],
        f["hybrid.run"],
        f["hybrid.start_observer"],
        f["hybrid.evaluate_now"],
    )


_compiling: threading.Event | None = None  # while set and not done: the plain execution
_this_thread = threading.local()  # .kernels: an execution forced for one thread


def kernels() -> Kernels:
    """The compiled entry points, or the plain ones until ``plain_until``'s event is set
    (with some of them compiled from ``compiled_for`` on)."""
    forced = getattr(_this_thread, "kernels", None)
    if forced is not None:
        return forced
    waiting = _compiling
    if waiting is None or waiting.is_set():
        return COMPILED
    return plain() if _staged is None else _staged


#: The entry points a first start compiles, in stages: what the playground steps (evaluations,
#: references, RKMK4 steps), then DOP853's whole runs with ideal links (the trade-off curve,
#: simulate's default), then RKMK4's whole runs; beside them, the closed loop with messages.
STEPPING = ("evaluate_into", "references", "reference_extrema", "rkmk4_advance")
ADAPTIVE_RUNS = (*STEPPING, "dop853_run")
FIXED_RUNS = ("rkmk4_run",)
LINKS = ("hybrid_run", "hybrid_start_observer", "hybrid_evaluate")
#: Some entry points compiled, the others still plain: what a first start uses from the
#: moment the compile has got that far (None: all plain).
_staged: Kernels | None = None


def compiled_for(names: tuple[str, ...]) -> None:
    """Use the compiled entry points ``names`` from now on; the others stay plain until
    ``plain_until``'s event is set."""
    global _staged
    ready, slow = COMPILED, plain()
    _staged = Kernels(*(getattr(ready if f in names else slow, f) for f in Kernels._fields))


@contextlib.contextmanager
def forced(entry_points: Kernels) -> Iterator[None]:
    """Run the body on ``entry_points`` in this thread, whatever the others use."""
    before = getattr(_this_thread, "kernels", None)
    _this_thread.kernels = entry_points
    try:
        yield
    finally:
        _this_thread.kernels = before


def compiled_in_this_thread(compiled: bool = True) -> contextlib.AbstractContextManager[None]:
    """Run the body on the compiled maths (``compiled=False``: the plain Python) in this
    thread, whatever the others use."""
    return forced(COMPILED if compiled else plain())


def plain_until(done: threading.Event | None) -> None:
    """Use the plain-Python execution until ``done`` is set (None: compiled from now on)."""
    global _compiling, _staged
    _compiling, _staged = done, None


def wait_until_compiled(
    timeout: float | None = None, names: tuple[str, ...] = Kernels._fields
) -> bool:
    """Wait (at most ``timeout`` s) until the entry points ``names`` (default: all) run
    compiled; True once they do.

    For background work that would be a hundred times slower as plain Python and would only
    take the CPU from the live simulation during a first start (the playground's trade-off
    curve)."""
    waiting = _compiling
    if waiting is None:
        return True
    staged = _staged  # read once: another thread may move it on
    if staged is not None and all(getattr(staged, f) is getattr(COMPILED, f) for f in names):
        return True
    return waiting.wait(timeout)
