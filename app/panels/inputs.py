"""Every value a browser sends for a GUI control, checked on the server before viser applies it.

The browser is not trusted to keep a slider in its range (a crafted message set a mass of 1e4
and a kick of 1e308) or to send the right type (*Selected UAV* = "abc"). ``check_update`` holds
each incoming ``GuiUpdateMessage`` against the control's own declaration: only ``value`` may be
sent; a number must be a finite real within the control's min/max; a vector has the control's
length and per-element bounds; a dropdown or button-group value must be one of its options; a
checkbox a bool; text is bounded in length. A refused update is not applied (the callbacks never
run) and the tab is told why in a notification; the values that pass then go through the same
pydantic models as scenario files (validation.py), which check what a range cannot (k distinct).

:func:`guard` puts the check in front of a GUI (the server's, or one tab's) before its first
control exists, so every panel is covered without touching the code that builds it.
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from typing import Any

import viser

from .. import viser_adapter

MAX_TEXT = 10_000
#: The latest refusals (for the log and for tests): what was refused and why.
REFUSED: deque[str] = deque(maxlen=200)


class InputRejectedError(ValueError):
    """A GUI value refused before it reached the session; the message says why."""


def _number(value: Any, lo: Any, hi: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputRejectedError(f"{what} = {value!r:.60}: not a number")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond any float
        raise InputRejectedError(f"{what}: the number is too large") from None
    if not math.isfinite(x):
        raise InputRejectedError(f"{what} = {value!r}: not a finite number")
    if lo is not None and x < float(lo):
        raise InputRejectedError(f"{what} = {x:g} is below its minimum {float(lo):g}")
    if hi is not None and x > float(hi):
        raise InputRejectedError(f"{what} = {x:g} is above its maximum {float(hi):g}")
    return x


def check_update(state: Any, updates: dict[str, Any]) -> None:
    """Raise InputRejectedError unless ``updates`` is a value this control could have sent."""
    what = str(getattr(state.props, "label", None) or "control")
    if set(updates) != {"value"}:
        names = ", ".join(sorted(map(str, updates))) or "nothing"
        raise InputRejectedError(
            f"{what}: only its value can be changed from the page, not {names}"
        )
    value, current, props = updates["value"], state.value, state.props
    options = getattr(props, "options", None)
    if state.is_button and options is None:  # a plain button sends True
        if value is not True:
            raise InputRejectedError(f"{what}: a button click must be true, not {value!r:.60}")
        return
    if options is not None:
        if not isinstance(value, str) or value not in tuple(options):
            raise InputRejectedError(f"{what} = {value!r:.60} is not one of its options")
        return
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise InputRejectedError(f"{what} = {value!r:.60}: must be true or false")
        return
    if isinstance(current, numbers.Real):
        _number(value, getattr(props, "min", None), getattr(props, "max", None), what)
        return
    if isinstance(current, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(current):
            raise InputRejectedError(f"{what}: must be {len(current)} numbers")
        lo = getattr(props, "min", None) or (None,) * len(current)
        hi = getattr(props, "max", None) or (None,) * len(current)
        for k, (x, a, b) in enumerate(zip(value, lo, hi, strict=True)):
            _number(x, a, b, f"{what}[{k + 1}]")
        return
    if isinstance(current, str):
        if not isinstance(value, str) or len(value) > MAX_TEXT:
            raise InputRejectedError(f"{what}: must be text of at most {MAX_TEXT} characters")
        return
    raise InputRejectedError(f"{what}: this control takes no input from the page")


def uav_index(value: Any, n: int) -> int:
    """The 0-based index of a *Selected UAV* value ("1" .. "n"); InputRejectedError otherwise."""
    try:
        k = int(str(value))
    except ValueError:
        raise InputRejectedError(f"Selected UAV = {value!r:.40}: not a UAV number") from None
    if not 1 <= k <= n:
        raise InputRejectedError(f"Selected UAV = {k}: there are UAVs 1 to {n}")
    return k - 1


def kick_vector(value: Any, limit: float) -> tuple[float, float, float]:
    """A kick displacement (m): three finite numbers, each within +-``limit``."""
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise InputRejectedError("Kick: must be three numbers (m, NED)")
    return tuple(_number(x, -limit, limit, f"Kick[{k + 1}]") for k, x in enumerate(value))  # type: ignore[return-value]


def check_pose(position: Any, wxyz: Any) -> None:
    """A drag-gizmo pose: a finite position within the scenario bound, a unit quaternion."""
    from formation_playground.scenario.scenario import MAX_DISTANCE

    if not isinstance(position, list | tuple) or len(position) != 3:
        raise InputRejectedError("gizmo position: must be three numbers")
    for k, x in enumerate(position):
        _number(x, -MAX_DISTANCE, MAX_DISTANCE, f"gizmo position[{k + 1}]")
    if not isinstance(wxyz, list | tuple) or len(wxyz) != 4:
        raise InputRejectedError("gizmo orientation: must be four numbers")
    q = [_number(x, -2.0, 2.0, f"gizmo orientation[{k + 1}]") for k, x in enumerate(wxyz)]
    if not 0.5 < math.sqrt(sum(x * x for x in q)) < 2.0:
        raise InputRejectedError("gizmo orientation: not a unit quaternion")


#: A tab's messages for one control are applied at most this often (per second); the latest
#: value wins (a slider dragged sends about 60 a second, a page that floods far more).
UPDATES_PER_S = 30.0
#: A tab's clicks (buttons) are applied at most this many a second, with a burst of as many;
#: more are dropped, and the tab is told once a second.
CLICKS_PER_S = 10.0


class InputPace:
    """When each message a page sends for a control may be applied: a control's values at most
    UPDATES_PER_S a second (later ones wait, and the newest replaces a waiting one), a tab's
    clicks at most CLICKS_PER_S a second (from a bucket of as many). One tab's flood then
    delays only that tab; the others' messages and frames keep their pace."""

    def __init__(
        self, updates_per_s: float = UPDATES_PER_S, clicks_per_s: float = CLICKS_PER_S
    ) -> None:
        self.interval, self.clicks_per_s = 1.0 / updates_per_s, clicks_per_s
        self._next: dict[Any, float] = {}  # (client, control) -> when its next value may go
        self._clicks: dict[Any, tuple[float, float]] = {}  # client -> (tokens, at)
        self._told: dict[Any, float] = {}  # client -> when it was last told of a drop
        self.dropped = 0

    def admit(self, key: tuple[Any, str], button: bool, now: float) -> float | None:
        client = key[0]
        if button:
            tokens, at = self._clicks.get(client, (self.clicks_per_s, now))
            tokens = min(self.clicks_per_s, tokens + (now - at) * self.clicks_per_s)
            if tokens < 1.0:
                self.dropped += 1
                self._clicks[client] = (tokens, now)
                return None
            self._clicks[client] = (tokens - 1.0, now)
            return now
        due = max(now, self._next.get(key, now))
        self._next[key] = due + self.interval
        if len(self._next) > 10_000:  # tabs come and go: forget the controls long idle
            self._next = {k: t for k, t in self._next.items() if t > now}
        return due

    def drop_notice(self, client: Any, now: float) -> str | None:
        """What to tell a tab whose click was dropped: once a second at most, else None."""
        if now - self._told.get(client, -1e9) < 1.0:
            return None
        self._told[client] = now
        return f"too many clicks: at most {self.clicks_per_s:g} a second are handled"


def guard(gui: viser.GuiApi) -> InputPace:
    """Check every value a page sends for a control of ``gui`` before viser applies it, at the
    pace of an InputPace (returned: it counts what it dropped)."""
    pace = InputPace()
    viser_adapter.check_gui_updates(gui, check_update, _refused, InputRejectedError, pace)
    return pace


def _refused(client: Any, exc: Exception) -> None:
    """Show the refusal in the tab that sent it (a notification)."""
    REFUSED.append(str(exc))
    if client is None:
        return
    try:
        client.add_notification(
            "Input refused", str(exc), color="red", auto_close_seconds=8.0,
            with_close_button=True,
        )  # fmt: skip
    except Exception as exc:  # the tab may be closing; the refusal itself already happened
        print(f"formation-playground: could not show a refusal: {exc!r}")
