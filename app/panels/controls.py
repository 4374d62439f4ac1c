"""How a page's message for a control reaches its callback, and how the server writes a control.

What a page sends is handled in the order it came, with the value it carried. viser stores a
sent value in the control and would then run a plain callback on its thread pool, later and in
no set order; meanwhile the panel may resync its widgets from the session (a new scenario came
in), and a resync from settings made before the message set the control back, so the callback
read the old value and the user's change was lost. Here each control's handler is async: viser
awaits it on its event loop as the message arrives, the handler takes the value the message
carried (``viser_adapter.sent_value``) and queues the callback on the tab's inbox, one thread that
handles the messages one at a time. A newer message from the same control makes an older one
still queued moot (a slider dragged on: only the newest value is applied); buttons send no
value to supersede, so every click is handled. A resync leaves a control with a queued message
as the user set it; the server's own writes to a control never count as edits.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from .. import viser_adapter


@dataclass(frozen=True)
class Received:
    """One message from a page: the control it changed, the value it sent, the sending tab."""

    target: Any
    value: Any
    client: Any

    def value_of(self, control: Any) -> Any:
        """``control``'s value: the one sent if it is this message's control (the control
        itself may hold an older value meanwhile, see the top), else the one it holds."""
        return self.value if control is self.target else control.value


Callback = Callable[[Received], None]


class Controls:
    """One tab's inbox for its controls' messages, and the server's writes to its controls."""

    def __init__(self, on_error: Callable[[str], None]) -> None:
        """``on_error(text)``: a callback that raised (a bad input) shows its message."""
        self.on_error = on_error
        #: The page's messages, handled one at a time in the order they came (see the top).
        self.inbox = ThreadPoolExecutor(max_workers=1, thread_name_prefix="panel-inbox")
        self._queued: dict[int, list[int]] = {}  # id(control): [messages queued, handled]
        self._lock = threading.Lock()

    def handler(self, callback: Callback) -> Callable[[Any], Coroutine[Any, Any, None]]:
        """A control's handler: ``callback`` runs on the inbox with the value the page sent."""

        async def on_message(event: Any) -> None:
            if event.client_id is None:  # the server wrote the control: not an edit
                return
            control = event.target
            received = Received(control, viser_adapter.sent_value(control), event.client)
            with self._lock:
                counts = self._queued.setdefault(id(control), [0, 0])
                counts[0] += 1
                number = counts[0]
            try:
                self.inbox.submit(self._handle, callback, received, number)
            except RuntimeError:  # the panel is closed (its tab has gone)
                return

        return on_message

    def _handle(self, callback: Callback, received: Received, number: int) -> None:
        with self._lock:
            newest = self._queued[id(received.target)][0]
        try:
            if number == newest or viser_adapter.is_button(received.target):
                callback(received)
        except Exception as exc:  # a bad input shows a message, never kills anything
            self.on_error(f"⚠ {type(exc).__name__}: {exc}")
        finally:
            with self._lock:
                self._queued[id(received.target)][1] = number

    def has_queued(self, control: Any) -> bool:
        """Whether a message from the page for ``control`` is queued and not yet handled."""
        with self._lock:
            queued, handled = self._queued.get(id(control), (0, 0))
        return handled < queued

    def show(self, handle: Any, value: Any, prop: str = "value") -> None:
        """Show ``value`` in a control (the server's write: never an edit). A control whose
        message from the page is still queued keeps the user's value: the resync that would
        set it back was made from settings older than that message."""
        if prop == "value" and self.has_queued(handle):
            return
        if getattr(handle, prop) != value:
            setattr(handle, prop, value)

    def close(self) -> None:
        """Drop the messages not yet handled (the tab has gone)."""
        self.inbox.shutdown(wait=False, cancel_futures=True)


def clip(value: float, bounds: tuple[float, float, float]) -> float:
    """``value`` within a widget's (min, max, step) range, as the widget can show it."""
    return float(min(bounds[1], max(bounds[0], value)))
