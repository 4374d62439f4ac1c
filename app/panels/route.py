"""The Route folder: a route's waypoints and cruise speed (formation kind 'path'; hidden
otherwise). A fixed pool of controls, shown or hidden, never removed (as the edge boxes)."""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..session import edits
from ..session.edits import Draft
from .controls import Controls, clip

#: Waypoint coordinates (m) and cruise speeds (m/s, step) the controls offer.
ROUTE_LIMIT = 1000.0
ROUTE_SPEED_RANGE = (0.5, 20.0, 0.5)


class RoutePanel:
    def __init__(self, gui: viser.GuiApi, controls: Controls, edit: Callable[..., None]) -> None:
        self.controls = controls
        self.route_folder = gui.add_folder("Route (waypoints)", expand_by_default=False)
        with self.route_folder:
            gui.add_markdown(
                "The formation frame flies a smooth curve through these points (m, NED: z is "
                "down). A point that makes the route unflyable is refused with the reason."
            )
            self.route_speed = gui.add_slider("Cruise speed (m/s)", *ROUTE_SPEED_RANGE, 4.0)
            self.waypoints = [
                gui.add_vector3(
                    f"Waypoint {k + 1}",
                    (0.0, 0.0, 0.0),
                    min=(-ROUTE_LIMIT,) * 3,
                    max=(ROUTE_LIMIT,) * 3,
                    step=0.5,
                    visible=False,
                )
                for k in range(edits.MAX_WAYPOINTS)
            ]
        self.route_folder.visible = False
        h = controls.handler
        self.route_speed.on_update(h(lambda e: edit(lambda d: edits.set_route_speed(d, e.value))))
        for k, box in enumerate(self.waypoints):
            box.on_update(
                h(lambda e, k=k: edit(lambda d: edits.set_waypoint(d, k, tuple(e.value))))
            )

    def sync(self, draft: Draft) -> None:
        show = self.controls.show
        formation = draft.get("formation") or {}
        route = formation.get("kind") == "path"
        show(self.route_folder, route, "visible")
        if not route:
            return
        points = formation["waypoints"]
        for k, box in enumerate(self.waypoints):
            shown = k < len(points)
            show(box, shown, "visible")
            if shown:
                limits = (-ROUTE_LIMIT, ROUTE_LIMIT, 0.0)
                show(box, tuple(clip(x, limits) for x in points[k]))
        if formation.get("speed") is not None:
            show(self.route_speed, clip(formation["speed"], ROUTE_SPEED_RANGE))
