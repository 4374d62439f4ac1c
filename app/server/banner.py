"""Viser's start-up banner, swallowed: the playground prints its own URL line.

Viser prints (with rich) a box with the bare URL when a server starts. With a token that URL is
refused, and in a notebook rich renders the box as an output of its own; the playground's line
(``serving ... at <url>``, with the token when one is required) is the one to follow.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_viser() -> Iterator[None]:
    """Swallow what viser prints with rich while the body runs (a server's start or stop)."""
    import rich
    from rich.console import Console

    previous = rich.get_console()
    rich._console = Console(file=io.StringIO(), force_jupyter=False)
    try:
        yield
    finally:
        rich._console = previous
