"""The Export folder: the fleet's scenario as JSON (optionally with its measured ``expect``
section) and its recent run as a Result npz, downloaded by the clicking tab."""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..session.session import Session
from .controls import Controls, Received


class ExportPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        session: Session,
        controls: Controls,
        *,
        fleet: Callable[[], int],
        on_message: Callable[[str], None],
    ) -> None:
        """``fleet()``: the fleet to export (compare mode: the one the Gains edit)."""
        self.session, self.fleet, self.on_message = session, fleet, on_message
        with gui.add_folder("Export", expand_by_default=False):
            gui.add_markdown(
                "The JSON runs headless: `formation-playground run FILE.json`. With measured "
                "values it also carries an `expect` section (what a headless run of it gives, "
                "with a margin): `formation-playground check FILE.json` then guards the setting. "
                "The npz holds the samples since the last edit or reset, with the settings in "
                "use now."
            )
            self.export_expect = gui.add_checkbox("…with measured values as 'expect'", False)
            self.download_json = gui.add_button("Download scenario (JSON)")
            self.download_npz = gui.add_button("Download recent run (npz)")
        self.download_json.on_click(controls.handler(self._send_json))
        self.download_npz.on_click(controls.handler(self._send_npz))

    def _send_json(self, received: Received) -> None:
        k = self.fleet()
        text = self.session.export_json(k, with_expect=self.export_expect.value)
        name = f"{self.session.exported_scenario(k).name}.json"
        _download(received, name, text.encode())

    def _send_npz(self, received: Received) -> None:
        k = self.fleet()
        try:
            content = self.session.export_npz(k)
        except ValueError as exc:
            self.on_message(f"⚠ {exc}")
            return
        _download(received, f"{self.session.exported_scenario(k).name}-recent.npz", content)


def _download(received: Received, name: str, content: bytes) -> None:
    if received.client is not None:
        received.client.send_file_download(name, content, save_immediately=True)
