"""A standalone HTML replay of a headless run (a Result npz), drawn by the playground's scene.

The scene is recorded with viser's scene serializer while a local, never-served ViserServer
(port 0 on 127.0.0.1) renders each frame; ``as_html()`` then gives one self-contained file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import viser

from formation_playground import Scenario

from .. import viser_adapter
from ..session.snapshot import Snapshot, attitude_error_angle
from .camera import CAMERA_OFFSET
from .scene import FormationScene

#: Replay frames per second of simulated time, and a cap on the number of frames.
FPS = 20.0
MAX_FRAMES = 2400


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
        server.initial_camera.position = tuple(CAMERA_OFFSET)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        server.initial_camera.up = (0.0, 0.0, -1.0)
        serializer = server.get_scene_serializer()
        scene = FormationScene(server.scene)
        previous = snaps[0].t
        for snap in snaps:
            if snap.t > previous:
                serializer.insert_sleep(snap.t - previous)
            previous = snap.t
            scene.render(snap)
        return serializer.as_html()
    finally:
        server.stop()
