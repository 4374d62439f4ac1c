"""Whether a tab is in the background: the page tells the server, which then sends it nothing.

A browser keeps reading a background tab's WebSocket, so the server cannot tell from the
socket. The page's script (sent as the slider-key fix in tab/view.py is) hides two buttons
with reserved labels at the end of the panel and, on every ``visibilitychange``, clicks one
of them: viser's client sends the click like any
other, and :class:`TabVisibility` reports it. A page that never reports is taken as visible.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import viser

from .. import viser_adapter

#: Labels no other control uses (a zero-width space first), so the script finds these two.
HIDDEN_LABEL = "\u200btab hidden"
VISIBLE_LABEL = "\u200btab visible"

SCRIPT = """
(() => {
  const labels = %s;
  const find = (text) =>
    Array.from(document.querySelectorAll("button")).find((b) => b.textContent === text);
  const hide = () => {
    for (const text of labels) {
      const button = find(text);
      if (button) button.style.display = "none";
    }
  };
  const timer = setInterval(hide, 250);
  setTimeout(() => clearInterval(timer), 30000);
  document.addEventListener("visibilitychange", () => {
    const button = find(document.visibilityState === "hidden" ? labels[0] : labels[1]);
    if (button) button.click();
  });
})();
"""


class TabVisibility:
    def __init__(self, gui: viser.GuiApi, on_change: Callable[[bool], None]) -> None:
        """``on_change(hidden)`` runs when the tab goes to the background or comes back."""
        self.hidden = False
        self._on_change = on_change
        self.hidden_button = gui.add_button(HIDDEN_LABEL)
        self.visible_button = gui.add_button(VISIBLE_LABEL)
        self.hidden_button.on_click(lambda event: self._set(True))
        self.visible_button.on_click(lambda event: self._set(False))
        source = SCRIPT % json.dumps([HIDDEN_LABEL, VISIBLE_LABEL])
        viser_adapter.run_javascript(gui, source)

    def _set(self, hidden: bool) -> Any:
        if hidden != self.hidden:
            self.hidden = hidden
            self._on_change(hidden)
