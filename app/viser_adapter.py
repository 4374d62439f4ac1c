"""Every use of viser's private API, in one place, checked against the tested version.

The playground is built on viser's public API. Where it needs more (checking a GUI value before
viser applies it, the server's HTTP and WebSocket handshake, a tab's outgoing buffer, batched
scene updates), the access is here and nowhere else, on the instances the playground made:
nothing of viser, websockets or rich is replaced for the process. The version is checked at
import, and the private attributes that exist on classes are checked there too; one that an
instance lacks fails at its first use with a message naming it (:class:`ViserChangedError`).
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import itertools
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import rich
import viser
from viser import _assignable_props_api, _gui_api, _messages
from viser.infra import _async_message_buffer, _infra

#: The viser release this module was written and tested against (pyproject pins ~=1.1.1).
TESTED = "1.1."


class ViserChangedError(RuntimeError):
    """viser no longer has what this adapter uses: the message names it."""


def _require(owner: Any, *names: str) -> None:
    for name in names:
        if not hasattr(owner, name):
            raise ViserChangedError(
                f"viser {viser.__version__}: {getattr(owner, '__name__', owner)}.{name} is "
                f"missing; formation_playground.app.viser_adapter was written for viser "
                f"{TESTED}x"
            )


def _get(obj: Any, name: str) -> Any:
    """``obj.name``, or ViserChangedError naming it."""
    try:
        return getattr(obj, name)
    except AttributeError:
        raise ViserChangedError(
            f"viser {viser.__version__}: {type(obj).__name__}.{name} is missing; "
            f"formation_playground.app.viser_adapter was written for viser {TESTED}x"
        ) from None


def _check_version() -> None:
    if not viser.__version__.startswith(TESTED):
        raise ImportError(
            f"formation-playground's playground was tested with viser {TESTED}x, not "
            f"{viser.__version__} (pyproject.toml pins viser~=1.1.1)"
        )
    _require(_gui_api.GuiApi, "_handle_gui_updates", "_resolve_client")
    _require(_assignable_props_api.AssignablePropsBase, "_cast_value_recursive", "_prop_hints")
    _require(_async_message_buffer.AsyncMessageBuffer, "sanctioned_dead_writes")
    _require(_infra.WebsockMessageHandler, "unregister_handler", "register_handler")
    _require(_infra.WebsockServer, "_background_worker", "disconnect_all_clients")
    _require(
        _messages, "GuiUpdateMessage", "RunJavascriptMessage", "SceneNodeUpdateMessage",
        "SetPositionMessage", "SetOrientationMessage", "ShareUrlRequest", "ShareUrlDisconnect",
    )  # fmt: skip
    # The websockets server of a viser server is a local of its start-up coroutine.
    start = [
        c for c in _infra.WebsockServer._background_worker.__code__.co_consts
        if inspect.iscode(c) and c.co_name == "start_server"
    ]  # fmt: skip
    if not start or _SERVE_LOCAL not in start[0].co_varnames:
        raise ViserChangedError(
            f"viser {viser.__version__}: WebsockServer._background_worker's start_server no "
            f"longer keeps its websockets server as {_SERVE_LOCAL!r}"
        )


#: The name viser's ``start_server`` gives the websockets Server it serves with.
_SERVE_LOCAL = "serve_future"
_check_version()


# ---- a GUI control ---------------------------------------------------------------------------
def is_button(handle: Any) -> bool:
    """Whether a GUI handle is a button (its messages carry no value to supersede)."""
    return bool(_get(handle, "_impl").is_button)


def declaration(handle: Any) -> Any:
    """What viser knows of a control: ``value``, ``props`` (label, min, max, options...),
    ``is_button``."""
    return _get(handle, "_impl")


#: The control and the value of the GUI message being handled: viser awaits a control's async
#: handlers inside its own handler, so they run in this context (see :func:`sent_value`).
_SENT: ContextVar[tuple[Any, Any]] = ContextVar("sent")


def sent_value(handle: Any) -> Any:
    """The value the page sent for ``handle``, when called from one of its async handlers;
    the control's own value otherwise.

    The control holds the sent value when viser calls the handler, but another thread (a
    resync of the panel) may write it in between: the message itself says what the user
    chose. Cast as viser casts it before storing it: to the type of the control's value,
    element by element for a vector."""
    current = handle.value
    try:
        uuid, value = _SENT.get()
    except LookupError:
        return current
    if uuid != handle._impl.uuid or value is None:
        return current
    if isinstance(current, tuple):
        return tuple(type(c)(x) for c, x in zip(current, value, strict=True))
    return type(current)(value)


class Pace(Protocol):
    """When a GUI message may be applied (panels/inputs.py's InputPace)."""

    def admit(self, key: Any, button: bool, now: float) -> float | None:
        """``now`` or a later time to apply it at, or None to drop it."""
        ...

    def drop_notice(self, client: Any, now: float) -> str | None:
        """What to tell the tab of a message dropped (None: nothing, this time)."""
        ...


def check_gui_updates(
    gui: viser.GuiApi,
    check: Callable[[Any, dict[str, Any]], None],
    refused: Callable[[Any, Exception], None],
    refusal: type[Exception],
    pace: Pace,
) -> None:
    """Before ``gui`` (the server's or one tab's) applies a value a page sent for one of its
    controls, ``check(declaration, updates)``; where it raises ``refusal``, the update is not
    applied (no callback runs) and ``refused(client, error)`` is told. ``pace`` says when an
    update may be applied. One it holds back waits on the event loop, with the tab's later
    messages behind it in the order they came; a newer one for a control already waiting
    takes its place (the latest value wins). A flood of messages then costs this check and a
    dictionary write each, not viser's handling and the panel's. The value the message carried
    is what :func:`sent_value` returns inside the control's handlers."""
    interface = _get(gui, "_websock_interface")
    handle_updates = _get(gui, "_handle_gui_updates")
    handles = _get(gui, "_gui_input_handle_from_uuid")
    #: Per tab, its held messages in the order they came, each with the time the pace gave it
    #: (None until it reaches the head): one per control (keyed by it), every click (by place).
    held: dict[Any, dict[str, tuple[Any, float | None]]] = {}
    wakers: set[asyncio.Task[None]] = set()  # the event loop keeps only weak references
    clicks = itertools.count()

    async def apply(client_id: Any, message: Any) -> None:
        token = _SENT.set((message.uuid, message.updates.get("value")))
        try:
            await handle_updates(client_id, message)
        finally:
            _SENT.reset(token)

    def dropped(client_id: Any) -> None:
        notice = pace.drop_notice(client_id, asyncio.get_running_loop().time())
        if notice is not None:
            refused(gui._resolve_client(client_id), refusal(notice))

    def wake_at(due: float, client_id: Any) -> None:
        def wake() -> None:
            task = asyncio.get_running_loop().create_task(release(client_id))
            wakers.add(task)
            task.add_done_callback(wakers.discard)

        asyncio.get_running_loop().call_at(due, wake)

    async def release(client_id: Any) -> None:
        """Apply the tab's held messages, in order, as far as the pace lets."""
        loop = asyncio.get_running_loop()
        queue = held.get(client_id, {})
        while queue:
            key, (message, due) = next(iter(queue.items()))
            handle = handles.get(message.uuid, None)
            if due is None:
                button = handle is not None and bool(handle._impl.is_button)
                due = pace.admit((client_id, message.uuid), button, loop.time())
                if due is None:
                    del queue[key]
                    dropped(client_id)
                    continue
                queue[key] = (message, due)
            if due > loop.time():
                wake_at(due, client_id)
                return
            del queue[key]
            if handle is not None and not handle._impl.removed and connected(client_id):
                await apply(client_id, message)
        held.pop(client_id, None)

    def connected(client_id: Any) -> bool:
        """Whether the tab is still there (a held message may outlive it)."""
        client = gui._resolve_client(client_id)
        return client is not None and not _get(message_buffer(client), "done")

    async def checked(client_id: Any, message: Any) -> None:
        handle = handles.get(message.uuid, None)
        if handle is None or handle._impl.removed:
            return  # viser's handler would ignore it too
        try:
            check(handle._impl, dict(message.updates))
        except refusal as exc:
            refused(gui._resolve_client(client_id), exc)
            return
        queue = held.get(client_id)
        if queue is not None:  # the tab's earlier messages wait: this one goes behind them
            if handle._impl.is_button:
                queue[f"{message.uuid}#{next(clicks)}"] = (message, None)  # every click counts
            else:  # the latest value wins, keeping the place and time of the one it replaces
                queue[message.uuid] = (message, queue.get(message.uuid, (None, None))[1])
            return
        loop = asyncio.get_running_loop()
        due = pace.admit((client_id, message.uuid), bool(handle._impl.is_button), loop.time())
        if due is None:
            dropped(client_id)
            return
        if due > loop.time():
            held[client_id] = {message.uuid: (message, due)}
            wake_at(due, client_id)
            return
        await apply(client_id, message)

    interface.unregister_handler(_messages.GuiUpdateMessage, handle_updates)
    interface.register_handler(_messages.GuiUpdateMessage, checked)


def run_javascript(gui: viser.GuiApi, source: str) -> None:
    """Run ``source`` in the page(s) of ``gui`` (a tab's own GUI: that tab only)."""
    _get(gui, "_websock_interface").queue_message(_messages.RunJavascriptMessage(source=source))


# ---- property assignments without viser's per-call type-hint comparisons ----------------------
#: dtype of each float-array property type hint (viser casts these with ``astype``).
_FLOAT_HINTS = {npt.NDArray[t]: np.dtype(t) for t in (np.float16, np.float32, np.float64)}
_F16, _F32, _F64, _U8 = (npt.NDArray[t] for t in (np.float16, np.float32, np.float64, np.uint8))


def cast(hint: Any, value: Any, prop_name: str) -> Any:
    """viser's ``_cast_value_recursive`` (1.1), step for step, against type aliases built once:
    viser builds ``npt.NDArray[...]`` anew for each comparison, recursively for every element
    of a tuple, which was most of a plot update's cost (three charts of up to eleven series, a
    few times a second per tab). tests/app/test_viser_adapter.py holds it equal to viser's on
    every property hint viser declares."""
    if hint == _F16:
        return np.asarray(value).astype(np.float16)
    elif hint == _F32:
        return np.asarray(value).astype(np.float32)
    elif hint == _F64:
        return np.asarray(value).astype(np.float64)
    elif hint == _U8 and "color" in prop_name:
        return _assignable_props_api.colors_to_uint8(value)
    if isinstance(value, np.ndarray):
        return value
    if (
        isinstance(value, tuple)
        and getattr(hint, "__origin__", None) is tuple
        and len(getattr(hint, "__args__", ())) == 2
        and hint.__args__[1] is ...
    ):
        element = hint.__args__[0]
        return tuple(cast(element, item, prop_name) for item in value)
    return value


def assign(handle: Any, name: str, value: Any) -> None:
    """``handle.name = value`` for a property that is not an array (a plot's tuple of series),
    as viser's setter does it, with :func:`cast`."""
    impl = declaration(handle)
    if impl.removed:
        raise RuntimeError(f"Cannot assign to {name!r} on a removed {type(handle).__name__}.")
    value = cast(_get(handle, "_prop_hints")[name], value, name)
    setattr(impl.props, name, value)
    handle._queue_update(name, value)
    handle._on_prop_assigned(name)


_dtypes: dict[tuple[type, str], np.dtype | None] = {}


def _cast_prop(handle: Any, name: str, value: Any) -> Any:
    """``value`` as viser's setter would cast it for ``handle.name``."""
    key = (type(handle), name)
    if key not in _dtypes:
        _dtypes[key] = _FLOAT_HINTS.get(_get(handle, "_prop_hints")[name])
    dtype = _dtypes[key]
    if dtype is not None:
        return np.asarray(value).astype(dtype)
    return cast(handle._prop_hints[name], value, name)


class FrameBatch:
    """One frame's scene updates, one message per node.

    viser's property setters send one message per property and cost 50-100 us each on the
    Python side (type casts, change checks, a lock and a wake-up of the event loop per
    message); a frame of the playground set about fifteen of them. Collect a frame's values
    with :meth:`props` and :meth:`pose`, then :meth:`send` queues one ``SceneNodeUpdateMessage``
    per node with all its changed properties, plus one position / orientation message per
    moved frame or label. The values are stored in the handles as viser's setters store them,
    so reading a handle back gives what was sent. viser's buffer keeps only the newest message
    per node and property set, so a slow tab still skips stale frames."""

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
            new = _cast_prop(handle, name, value)
            current = getattr(impl.props, name)
            if isinstance(new, np.ndarray):
                if hasattr(current, "dtype") and new.dtype != current.dtype:
                    new = new.astype(current.dtype)
                if np.array_equal(new, current):  # a paused run: nothing to send
                    continue
                if new is value:
                    new = new.copy()  # the wire copy must not alias the caller's array
                setattr(impl.props, name, new.copy())  # nor the handle's own
            elif current == new:
                continue
            else:
                setattr(impl.props, name, new)
            updates[name] = new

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


# ---- a tab's outgoing messages ----------------------------------------------------------------
def message_buffer(client: viser.ClientHandle) -> Any:
    """The tab's outgoing message buffer."""
    return _get(client, "_websock_connection").get_message_buffer()


def last_message(buffer: Any) -> int:
    """The id of the last message queued in ``buffer``."""
    return int(_get(buffer, "message_counter")) - 1


def last_read(buffer: Any) -> int:
    """The id of the last message the tab's socket has taken from ``buffer`` (-1: none)."""
    return max(_get(buffer, "generator_cursors").values(), default=-1)


def dead_writes_ok(buffer: Any) -> contextlib.AbstractContextManager[None]:
    """A block whose writes to the buffer of a closed tab are expected: viser warns of any
    write to a closed connection, and a frame already on its way when a tab closes is one."""
    return buffer.sanctioned_dead_writes()


def canvas_size(camera: viser.CameraHandle) -> tuple[int, int]:
    """(width, height) of the tab's canvas in pixels, (0, 0) until it has reported one."""
    state = _get(camera, "_state")
    return int(state.image_width), int(state.image_height)


# ---- the server ------------------------------------------------------------------------------
def event_loop(server: viser.ViserServer) -> asyncio.AbstractEventLoop:
    """viser's event loop (its server thread's)."""
    loop = _get(_get(server, "_websock_server"), "_background_event_loop")
    if loop is None:
        raise ViserChangedError("viser's WebsockServer has no event loop once started")
    return loop


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """What viser prints with rich in the body, in this thread, is swallowed: its start-up
    banner shows the bare URL, which a server with a token refuses, and in a notebook rich
    renders it as an output of its own. rich's capture is per thread; in a notebook, ending a
    capture displays what is left (an empty block), so rich is quiet for that instant."""
    console = rich.get_console()
    console.begin_capture()
    try:
        yield
    finally:
        jupyter, quiet_before = console.is_jupyter, console.quiet
        console.quiet = quiet_before or jupyter
        try:
            console.end_capture()
        finally:
            console.quiet = quiet_before


def quiet_server_thread(server: viser.ViserServer) -> None:
    """What viser's server thread prints with rich from now on is swallowed (its "Server
    stopped" line when the playground closes); the capture is that thread's own."""
    asyncio.run_coroutine_threadsafe(_begin_capture(), event_loop(server)).result(timeout=10)


async def _begin_capture() -> None:
    rich.get_console().begin_capture()


def refuse_share_url(server: viser.ViserServer, on_request: Callable[[], None]) -> None:
    """No public share-URL tunnel: viser opens one when any tab sends ``ShareUrlRequest``, and
    ``configure_theme(show_share_button=False)`` only hides the button. The request is counted
    (``on_request``) and answered with nothing."""
    ws = _get(server, "_websock_server")
    handlers = _get(ws, "_incoming_handlers")
    for message in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        if message in handlers:
            ws.unregister_handler(message)
    ws.register_handler(_messages.ShareUrlRequest, lambda client_id, message: on_request())


def guard_handshakes(
    server: viser.ViserServer,
    process_request: Callable[[Callable[..., Any] | None], Callable[..., Any]],
) -> None:
    """Every HTTP request and WebSocket upgrade ``server`` receives from now on goes through
    ``process_request(viser's own)`` (websockets' ``process_request`` hook: it may answer, or
    return None to go on to viser's), on this server's websockets Server only. Connections
    made before the call are closed: their tabs reconnect through the guard."""

    async def install() -> None:
        ws_server = _serving(server)
        ws_server.process_request = process_request(ws_server.process_request)

    asyncio.run_coroutine_threadsafe(install(), event_loop(server)).result(timeout=10)
    _get(server, "_websock_server").disconnect_all_clients()


def _serving(server: viser.ViserServer) -> Any:
    """The websockets Server of ``server``: a local of viser's running ``start_server``
    coroutine (call on viser's event loop, where that coroutine is suspended)."""
    for task in asyncio.all_tasks():
        frame = getattr(task.get_coro(), "cr_frame", None)
        if frame is not None and frame.f_code.co_name == "start_server":
            ws_server = frame.f_locals.get(_SERVE_LOCAL)
            if ws_server is not None and hasattr(ws_server, "process_request"):
                return ws_server
    raise ViserChangedError(f"viser {viser.__version__}: no websockets server found to guard")
