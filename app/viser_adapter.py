"""Every use of viser's private API, in one place, checked against the tested version.

The playground is built on viser's public API; where it needs more (a control's declaration,
a tab's outgoing buffer, the server's event loop), the access is here and nowhere else, so that
an upgrade of viser breaks this module, loudly, and nothing else.
"""

from __future__ import annotations

from typing import Any


def is_button(handle: Any) -> bool:
    """Whether a GUI handle is a button (its messages carry no value to supersede)."""
    return bool(handle._impl.is_button)
