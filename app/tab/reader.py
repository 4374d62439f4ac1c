"""Whether a tab has read what it was last sent.

Viser keeps one outgoing buffer per tab; a producer task on its event loop takes windows of
messages from it and awaits the socket. The producer's cursor stops
where the socket stops accepting, when the tab stops reading (a stalled or throttled browser)
or the event loop is behind. A view marks the buffer's last message id after drawing a frame
and draws the next one only once the cursor has passed it: at most one frame per tab is in
flight, and a tab that reads nothing costs nothing.

(The buffer's ids and cursor are viser's private API: viser_adapter.py reads them.)
"""

from __future__ import annotations

from typing import Any

from .. import viser_adapter


class TabReader:
    def __init__(self, buffer: Any) -> None:
        self._buffer = buffer
        self._mark = -1  # the last message id of the last frame drawn
        self.skipped = 0  # frames not drawn because the previous one was still unread

    def mark(self) -> None:
        """Call after queueing a frame."""
        if self._buffer is not None:
            self._mark = viser_adapter.last_message(self._buffer)

    def caught_up(self) -> bool:
        """The tab has taken every message up to the last frame (always True without a
        buffer, e.g. the shared scene, where viser itself drops stale frames per tab)."""
        if self._buffer is None:
            return True
        if viser_adapter.last_read(self._buffer) >= self._mark:
            return True
        self.skipped += 1
        return False
