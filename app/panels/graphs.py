"""The Graphs folder: the position graph A (a_ij) and the velocity graph B (b_ij) of (14), set
by topology for both or each, or edge by edge for small fleets."""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..session import edits
from ..session.edits import Draft
from .controls import Controls

TOPOLOGY_BUTTONS = ("chain", "ring", "star", "complete", "none")


class GraphsPanel:
    def __init__(self, gui: viser.GuiApi, controls: Controls, edit: Callable[..., None]) -> None:
        """``edit(change, edges=True)``: a validated edit; the edge boxes follow it at once."""
        self.gui, self.controls, self.edit = gui, controls, edit
        with gui.add_folder("Graphs"):
            gui.add_markdown(
                "**A** (positions, a_ij): thick blue lines. **B** (velocities, b_ij): thin "
                "orange lines, drawn slightly above."
            )
            self.topology_both = gui.add_button_group("Both graphs", TOPOLOGY_BUTTONS)
            self.topology_a = gui.add_button_group("Graph A", TOPOLOGY_BUTTONS)
            self.topology_b = gui.add_button_group("Graph B", TOPOLOGY_BUTTONS)
            self.edges_folder = gui.add_folder("Edges", expand_by_default=False)
        for graph, group in (
            ("both", self.topology_both),
            ("position", self.topology_a),
            ("velocity", self.topology_b),
        ):
            group.on_click(
                controls.handler(
                    lambda e, graph=graph: edit(
                        lambda d: edits.set_topology(d, graph, e.value), edges=True
                    )
                )
            )
        self.edge_boxes: dict[tuple[str, int, int], viser.GuiCheckboxHandle] = {}
        self._edge_pool = self._build_edge_pool()

    def _build_edge_pool(self) -> dict[tuple[str, int, int], viser.GuiCheckboxHandle]:
        """One checkbox per possible edge of the largest fleet that gets checkboxes, made
        once and shown or hidden as the fleet changes. Removing and re-adding them on every
        count change made viser's client log "Tried to update non-existent component"."""
        m = edits.MAX_UAVS_WITH_EDGE_CHECKBOXES
        pool: dict[tuple[str, int, int], viser.GuiCheckboxHandle] = {}
        with self.edges_folder:
            self._edge_note = self.gui.add_markdown(
                f"Per-edge checkboxes are shown for up to {m} UAVs; use the topology buttons.",
                visible=False,
            )
            for graph, tag in (("position", "A"), ("velocity", "B")):
                for i in range(m):
                    for j in range(i + 1, m):
                        box = self.gui.add_checkbox(f"{tag}: {i + 1}–{j + 1}", False, visible=False)
                        box.on_update(
                            self.controls.handler(
                                lambda e, graph=graph, i=i, j=j: self.edit(
                                    lambda d: edits.set_edge(d, graph, i, j, e.value)
                                )
                            )
                        )
                        pool[(graph, i, j)] = box
        return pool

    def resize(self, n: int) -> None:
        """Show the edge boxes of ``n`` UAVs (none past the largest fleet that gets them)."""
        show = self.controls.show
        too_many = n > edits.MAX_UAVS_WITH_EDGE_CHECKBOXES
        show(self._edge_note, too_many, prop="visible")
        self.edge_boxes = {}
        for key, box in self._edge_pool.items():
            shown = not too_many and key[2] < n
            show(box, shown, prop="visible")
            if shown:
                self.edge_boxes[key] = box

    def sync(self, draft: Draft) -> None:
        present = {
            "position": set(edits.position_edges(draft)),
            "velocity": set(edits.velocity_edges(draft)),
        }
        for (graph, i, j), box in list(self.edge_boxes.items()):
            self.controls.show(box, (i, j) in present[graph])
