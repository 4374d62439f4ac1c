"""One frame's scene updates, one message per node (uses viser 1.1.1 internals, isolated here).

Viser's property setters send one message per property and cost 50–100 µs each on the
Python side (type casts, change checks with ``np.allclose``, a lock and a wake-up of the
event loop per message); a frame of the playground set about fifteen of them, and forty tabs
at 30 frames/s spent most of the server's time there (benchmarks/classroom_load.py
--profile). :class:`FrameBatch` collects a frame's values and queues one
``SceneNodeUpdateMessage`` per node with all its changed properties, plus one
``SetPositionMessage`` / ``SetOrientationMessage`` per moved frame or label. It stores the
values in the handles as viser's setters do, so reading a handle back gives what was sent.
Viser's buffer keeps only the newest message per node and property set, so a slow tab still
skips stale frames.

Private viser API used (all of it here): ``handle._impl`` (``props``, ``name``, ``api``,
``position``, ``wxyz``, ``removed``), ``handle._prop_hints``, ``handle._cast_value_recursive``,
``SceneApi._queue_scene_message`` and ``viser._messages``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from viser import _messages

#: dtype of each float-array property type hint (viser casts these with ``astype``).
_FLOAT_HINTS = {npt.NDArray[t]: np.dtype(t) for t in (np.float16, np.float32, np.float64)}
#: (handle class, property) -> the dtype its arrays are sent in, or None: viser's own cast.
_dtypes: dict[tuple[type, str], np.dtype | None] = {}


def _cast(handle: Any, name: str, value: Any) -> Any:
    """``value`` as viser's setter would cast it; float arrays without viser's slow typing
    comparisons (its cast compares each hint with ``npt.NDArray[...]`` on every call)."""
    key = (type(handle), name)
    if key not in _dtypes:
        _dtypes[key] = _FLOAT_HINTS.get(handle._prop_hints[name])
    dtype = _dtypes[key]
    if dtype is not None:
        return np.asarray(value).astype(dtype)
    return handle._cast_value_recursive(handle._prop_hints[name], value, name)


class FrameBatch:
    """Collect with :meth:`props` and :meth:`pose`, then :meth:`send` once per frame."""

    def __init__(self) -> None:
        self._props: dict[int, tuple[Any, dict[str, Any]]] = {}
        self._poses: list[tuple[Any, _messages.Message]] = []  # (the node's scene, message)

    def props(self, handle: Any, **values: Any) -> None:
        """Property updates of one node (``points``, ``batched_positions``, ...)."""
        impl = getattr(handle, "_impl", None)
        if impl is None:  # not a viser handle (a test double): plain attribute writes
            for name, value in values.items():
                setattr(handle, name, value)
            return
        if impl.removed:
            return
        _, updates = self._props.setdefault(id(handle), (handle, {}))
        for name, value in values.items():
            cast = _cast(handle, name, value)
            current = getattr(impl.props, name)
            if isinstance(cast, np.ndarray):
                if hasattr(current, "dtype") and cast.dtype != current.dtype:
                    cast = cast.astype(current.dtype)
                if np.array_equal(cast, current):  # a paused run: nothing to send
                    continue
                if cast is value:
                    cast = cast.copy()  # the wire copy must not alias the caller's array
                setattr(impl.props, name, cast.copy())  # nor the handle's own
            elif current == cast:
                continue
            else:
                setattr(impl.props, name, cast)
            updates[name] = cast

    def pose(
        self,
        handle: Any,
        position: np.ndarray | None = None,
        wxyz: np.ndarray | None = None,
        tolerance: float = 0.0,
    ) -> None:
        """A new position and/or orientation of a frame or label, sent when it changed: when
        the position moved more than ``tolerance`` (m, per axis) from the one last sent."""
        impl = getattr(handle, "_impl", None)
        if impl is None:  # not a viser handle (a test double): plain attribute writes
            for name, value in (("position", position), ("wxyz", wxyz)):
                if value is not None:
                    setattr(handle, name, value)
            return
        if impl.removed:
            return
        if position is not None:
            p = np.asarray(position, dtype=float)
            if tolerance:
                changed = bool(np.abs(p - impl.position).max() > tolerance)
            else:
                changed = not np.array_equal(p, impl.position)
            if changed:
                impl.position[:] = p
                message = _messages.SetPositionMessage(impl.name, tuple(p.tolist()))
                self._poses.append((impl.api, message))
        if wxyz is not None:
            q = np.asarray(wxyz, dtype=float)
            if not np.array_equal(q, impl.wxyz):
                impl.wxyz[:] = q
                message = _messages.SetOrientationMessage(impl.name, tuple(q.tolist()))
                self._poses.append((impl.api, message))

    def send(self) -> int:
        """Queue the collected messages (call inside the scene's ``atomic()``); how many."""
        sent = 0
        for handle, updates in self._props.values():
            if updates:
                message = _messages.SceneNodeUpdateMessage(handle._impl.name, updates)
                handle._impl.api._queue_scene_message(message)
                sent += 1
        for api, message in self._poses:
            api._queue_scene_message(message)
            sent += 1
        self._props.clear()
        self._poses.clear()
        return sent
