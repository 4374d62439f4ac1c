"""The 3D replay of a headless run, inline in a Jupyter notebook (``show(result)``).

The replay is the standalone HTML of ``replay.py`` (viser's client and the recorded scene in one
file), shown in an ``<iframe srcdoc=...>``: it needs no server, no network and no widget
extension, so it works in a plain ``jupyter lab`` and in an exported notebook alike. A 30 s run
of five UAVs is about 1 MB of output.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING

from formation_playground import files

from .scene.replay import FPS, replay_html

if TYPE_CHECKING:
    from formation_playground import Result


class InlineReplay:
    """A replay that a notebook displays inline (its ``_repr_html_``) or ``save`` writes."""

    def __init__(self, page: str, height: int = 520) -> None:
        self.page, self.height = page, height

    def _repr_html_(self) -> str:
        return (
            f'<iframe srcdoc="{html.escape(self.page, quote=True)}" '
            f'style="width: 100%; height: {self.height}px; border: 0" allowfullscreen></iframe>'
        )

    def save(self, path: str | Path) -> Path:
        """The standalone page (as ``formation-playground replay`` writes it), atomically."""
        return files.write_bytes(path, self.page.encode(), "replay")


def show(result: Result, height: int = 520, fps: float = FPS) -> InlineReplay:
    """The run's 3D replay, inline: the fleet framed over the whole run (replay.replay_view),
    ``height`` px tall, ``fps`` frames per second of simulated time."""
    page = replay_html(result.scenario, result.arrays(), fps)
    return InlineReplay(page, height)
