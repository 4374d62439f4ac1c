"""app/viser_adapter.py: viser's private API used in one place, on the playground's own
instances, nothing of viser replaced for the process."""

from __future__ import annotations

import inspect
from typing import get_type_hints

import numpy as np
import pytest
import viser
import viser._messages as messages
from viser import _assignable_props_api, _gui_api, _scene_api

from formation_playground.app import viser_adapter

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

    _cast_value_recursive = _assignable_props_api.AssignablePropsBase._cast_value_recursive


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
            expected = Viser()._cast_value_recursive(hint, value, name)
        except Exception as exc:  # viser refuses it: so must the adapter, the same way
            with pytest.raises(type(exc)):
                viser_adapter.cast(hint, value, name)
            continue
        got = viser_adapter.cast(hint, value, name)
        assert same(got, expected), (cls, name, hint)


def test_a_plot_assigned_through_the_adapter_is_what_viser_s_setter_stores_and_sends() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        ours = server.gui.add_uplot((np.zeros(2), np.zeros(2)), series=({}, {}))
        theirs = server.gui.add_uplot((np.zeros(2), np.zeros(2)), series=({}, {}))
        sent: list[tuple[str, object]] = []
        for handle in (ours, theirs):
            handle._queue_update = lambda name, value, sent=sent: sent.append((name, value))
        data = (np.array([0.0, 1.0, 2.0]), np.array([3, 4, 5], dtype=np.int64))
        viser_adapter.assign(ours, "data", data)
        theirs.data = data
        assert same(ours.data, theirs.data)
        assert sent[0][0] == sent[1][0] == "data" and same(sent[0][1], sent[1][1])
    finally:
        server.stop()


def test_nothing_of_viser_is_replaced_for_the_process() -> None:
    """The methods and functions the playground used to replace are viser's, websockets' and
    rich's own after a playground ran in this process."""
    from formation_playground import load_preset
    from formation_playground.app.server.playground import Playground

    Playground(load_preset("paper-social"), port=0).close()

    for owner, name in (
        (_gui_api.GuiApi, "_handle_gui_updates"),
        (_scene_api.SceneApi, "_handle_transform_controls_updates"),
        (_assignable_props_api.AssignablePropsBase, "_cast_value_recursive"),
    ):
        assert getattr(owner, name).__module__.startswith("viser."), (owner, name)
    import rich
    import websockets.asyncio.server as ws

    assert ws.serve.__module__ == "websockets.asyncio.server"
    assert type(rich.get_console()).__module__ == "rich.console"


def test_the_adapter_refuses_another_viser_version(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(viser, "__version__", "2.0.0")
    with pytest.raises(ImportError, match=r"tested with viser 1\.1"):
        viser_adapter._check_version()


def test_a_missing_private_attribute_is_named() -> None:
    class Stub:
        pass

    with pytest.raises(viser_adapter.ViserChangedError, match=r"Stub\._state is missing"):
        viser_adapter.canvas_size(Stub())  # type: ignore[arg-type]
