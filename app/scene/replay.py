"""A standalone HTML replay of a headless run (a Result npz), drawn by the playground's scene.

The scene is recorded with viser's scene serializer while a local, never-served ViserServer
(port 0 on 127.0.0.1) renders each frame; ``as_html()`` then gives one self-contained file.
As the playground's follow view does, the scene keeps the formation frame's origin ρ_f where
the camera looks, and the camera is framed once on the fleet's extent around ρ_f over the
whole run (camera.frame, as *Frame the fleet*), with labels sized to the formation's spacing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
from scipy.spatial.distance import pdist

from formation_playground import Scenario

from .. import viser_adapter
from ..session.snapshot import Snapshot, attitude_error_angle
from . import camera
from .scene import BODY_SIZE, FormationScene, SceneRoot, ViewOptions

#: Replay frames per second of simulated time, and a cap on the number of frames.
FPS = 20.0
MAX_FRAMES = 2400
#: The canvas aspect (width / height) a replay is framed for: about the narrowest it is shown
#: at (a notebook cell, ~800 px wide, at show()'s 520 px); a wider canvas has room to spare.
ASPECT = 1.5
#: A label's text height, as a fraction of the formation's spacing (the smallest distance
#: between two UAVs' references): "UAV 5" is then about 0.6 of a spacing wide, so the labels
#: of neighbours do not run into each other whatever the camera's distance.
LABEL_OF_SPACING = 0.2


@dataclass(frozen=True)
class ReplayView:
    """Where a replay's camera is (scene frame, NED) and how its labels are sized."""

    position: np.ndarray
    look_at: np.ndarray
    fov: float  # vertical, rad
    label_height: float | None  # m; None: one UAV, no spacing to size by


#: The playground's camera presets a replay may take, the chase view first (the default view
#: of one fleet in the playground, and the replay's with one UAV).
VIEWS = ("follow", "broadside", "top-down")


def replay_view(snaps: list[Snapshot], body_size: float = BODY_SIZE) -> ReplayView:
    """The camera of the preset that shows the formation's UAVs furthest apart, framed on every
    UAV and ghost of every frame as the scene draws them (relative to ρ_f), padded as *Frame
    the fleet* pads them. A formation seen along its own line (the paper's diagonal from the
    chase view) stacks its UAVs and their labels; from the side they stand apart."""
    drawn = np.concatenate([
        np.concatenate([s.position, s.reference_position]) - s.formation_position for s in snaps
    ])  # fmt: skip
    points = camera.fleet_points(drawn, body_size)
    references = snaps[0].reference_position - snaps[0].formation_position
    best: tuple[float, ReplayView] | None = None
    for name in VIEWS:
        preset = camera.PRESETS[name]
        fov = float(np.radians(preset.fov_deg))
        position, look_at = camera.frame(points, preset.direction, fov, ASPECT, preset.margin)
        view = ReplayView(position, look_at, fov, None)
        if len(references) < 2:
            return view
        pixels, _ = camera.project(
            references, position, camera.basis(preset.direction), fov, ASPECT, 1.0
        )  # in canvas heights
        apart = float(pdist(pixels).min())
        if best is None or apart > best[0]:
            best = (apart, view)
    assert best is not None
    view = best[1]
    spacing = float(pdist(snaps[0].reference_position).min())
    label_height = LABEL_OF_SPACING * spacing if spacing > 0 else None
    return ReplayView(view.position, view.look_at, view.fov, label_height)


def load_run(path: str | Path) -> tuple[Scenario, dict[str, np.ndarray]]:
    """The scenario and arrays of an npz written by ``Result.save``, checked as untrusted
    input (ResultFileError names the file and the reason; see result_file.py)."""
    from formation_playground.results.result_file import read_result

    return read_result(path)


def frames(scenario: Scenario, arrays: dict[str, np.ndarray], fps: float = FPS) -> list[Snapshot]:
    """Snapshots at about ``fps`` per second of sim time (at most MAX_FRAMES)."""
    t = arrays["t"]
    if len(t) < 2:
        idx = np.arange(len(t))
    else:
        stride = max(1, round((1.0 / fps) / float(np.median(np.diff(t)))))
        idx = np.arange(0, len(t), stride)
        if len(idx) > MAX_FRAMES:
            idx = np.linspace(0, len(t) - 1, MAX_FRAMES).astype(int)
    mass = np.array([u.mass for u in scenario.uavs], dtype=float)
    pe = np.array(scenario.position_edges, dtype=int).reshape(-1, 2)
    ve = np.array(scenario.effective_velocity_edges, dtype=int).reshape(-1, 2)
    return [
        Snapshot(
            t=float(t[k]),
            position=arrays["position"][k],
            attitude=arrays["attitude"][k],
            reference_position=arrays["reference_position"][k],
            reference_attitude=arrays["reference_attitude"][k],
            formation_position=arrays["formation_position"][k],
            formation_attitude=arrays["formation_attitude"][k],
            thrust=arrays["thrust"][k],
            mass=mass,
            p_e=arrays["p_e"][k],
            attitude_error=attitude_error_angle(arrays["attitude_error"][k]),
            position_edges=pe,
            velocity_edges=ve,
            gravity=float(scenario.gravity),
        )
        for k in idx
    ]


def replay_html(scenario: Scenario, arrays: dict[str, np.ndarray], fps: float = FPS) -> str:
    snaps = frames(scenario, arrays, fps)
    if not snaps:
        raise ValueError("the run has no samples")
    with viser_adapter.quiet():  # no banner: this server only records the scene
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    viser_adapter.quiet_server_thread(server)
    try:
        viser_adapter.refuse_share_url(server, lambda: None)
        view = replay_view(snaps)
        server.initial_camera.position = tuple(view.position)
        server.initial_camera.look_at = tuple(view.look_at)
        server.initial_camera.up = camera.WORLD_UP
        server.initial_camera.fov = view.fov
        serializer = server.get_scene_serializer()
        root = SceneRoot(server.scene)
        scene = FormationScene(server.scene, options=ViewOptions(label_height=view.label_height))
        previous = snaps[0].t
        for snap in snaps:
            if snap.t > previous:
                serializer.insert_sleep(snap.t - previous)
            previous = snap.t
            root.track(snap)
            scene.render(snap, root.shift)
        return serializer.as_html()
    finally:
        server.stop()
