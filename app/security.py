"""Keeping the playground local: no share-URL tunnel, loud warnings when exposed."""

from __future__ import annotations

import viser
from viser import _messages

LOCAL_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


class ShareUrlRefused:
    """Replaces viser's ``request_share_url`` handler: counts requests, opens nothing.

    Viser registers a handler that opens a public tunnel when any tab sends
    ``ShareUrlRequest``; ``configure_theme(show_share_button=False)`` only hides the button.
    """

    def __init__(self) -> None:
        self.refused = 0

    def __call__(self, client_id: object, message: object) -> None:
        self.refused += 1


def disable_share_url(server: viser.ViserServer) -> ShareUrlRefused:
    """Remove viser's share-URL handlers and make the server-side method a no-op."""
    ws = server._websock_server
    for message in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        if message in ws._incoming_handlers:
            ws.unregister_handler(message)
    refusal = ShareUrlRefused()
    ws.register_handler(_messages.ShareUrlRequest, refusal)

    def refuse(*args: object, **kwargs: object) -> None:
        refusal.refused += 1
        return None

    # Belt and braces: anything that still calls the method gets nothing either.
    server.request_share_url = refuse  # type: ignore[method-assign]
    return refusal


def is_exposed(host: str) -> bool:
    return host not in LOCAL_HOSTS


def exposure_warning(host: str) -> str | None:
    if not is_exposed(host):
        return None
    return (
        f"warning: listening on {host}: anyone who can reach this address can open the "
        "playground and drive its simulations (there is no authentication). Use --host "
        "127.0.0.1 to keep it on this machine."
    )
