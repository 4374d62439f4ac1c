"""Camera presets and the projection maths of a viser camera (pure numpy).

Viser reports each client's camera as a position, an orientation ``wxyz`` whose rotation
matrix has columns (x right, y down, z forward), a vertical field of view and the canvas size
in pixels. :func:`project` maps scene points to pixels exactly as that pinhole camera does;
:func:`frame` places a camera looking along a direction so that a set of points fills the
view. The presets are plain data: a viewing direction, a fov and whether to follow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser.transforms as vtf

Array = np.ndarray

#: Where a new camera sits relative to the formation (NED: -z is up): behind, left, above.
CAMERA_OFFSET = np.array([-6.0, -5.0, -4.5])


#: Width of viser's control panel (px), which covers the right of the canvas.
PANEL_PX = 400.0
#: The scene's up direction (NED: -z is up); viser's orbit controls keep it up on screen.
WORLD_UP = (0.0, 0.0, -1.0)


@dataclass(frozen=True)
class CameraPreset:
    name: str  # the button's label
    direction: tuple[float, float, float]  # where the camera looks (scene frame, NED)
    fov_deg: float  # vertical field of view
    follow: bool  # the scene keeps the formation frame where the camera looks
    margin: float = 0.1  # fraction of the view left free around the framed points


#: Broadside: looking along -y at the x–z plane (the direction of flight, +x, to the right),
#: 10° from above so the flat bodies are not seen edge-on and turned 10° so the diagonal
#: formation takes less width; the departures of the paper's run (mostly along x) are seen at
#: nearly full length and a narrow fov keeps depth from shrinking the far UAVs. (Chosen by
#: projecting the paper's runs: the social UAV 1 then leaves its ghost by ~30 px at
#: 1600 × 1000, the non-social one by ~0.2 px.) Top-down: looking down (+z in NED), tilted
#: by 3° so that "up" on screen is defined: the direction of flight (+x) points up. Follow:
#: the chase view from behind, left and above. Free: the formation moves in absolute
#: coordinates and the camera stays put (use "frame the fleet").
PRESETS = {
    "broadside": CameraPreset("broadside", (-0.171, -0.970, 0.174), 12.0, True, 0.05),
    "top-down": CameraPreset("top-down", (0.05, 0.0, 1.0), 12.0, True),
    "follow": CameraPreset("follow", (6.0, 5.0, 4.5), 50.0, True),
    "free": CameraPreset("free", (6.0, 5.0, 4.5), 50.0, False),
}


def basis(direction: Array, up: Array = WORLD_UP) -> Array:
    """The camera rotation (columns x right, y down, z forward) viser builds from a view
    direction and an up vector."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    u = np.asarray(up, dtype=float)
    y = -(u - np.dot(u, z) * z)
    norm = np.linalg.norm(y)
    if norm < 1e-9:
        raise ValueError("camera up vector is parallel to the view direction")
    y = y / norm
    return np.stack([np.cross(y, z), y, z], axis=1)


def visible_centre(width: float, panel_px: float = PANEL_PX) -> float:
    """Where (0 left, 1 right) the part of the canvas left of the panel has its centre."""
    if width <= 2 * panel_px:
        return 0.5
    return 0.5 * (width - panel_px) / width


def rotation(wxyz: Array) -> Array:
    return np.asarray(vtf.SO3(np.asarray(wxyz, dtype=float)).as_matrix())


def project(
    points: Array, position: Array, R: Array, fov: float, width: float, height: float
) -> tuple[Array, Array]:
    """Pixel coordinates (N, 2), origin top-left, and depths (N,) of scene points seen by a
    pinhole camera at ``position`` with rotation ``R`` (camera to scene) and vertical ``fov``
    (rad) on a ``width`` × ``height`` canvas."""
    pc = (np.asarray(points, dtype=float) - np.asarray(position, dtype=float)) @ R
    focal = 0.5 * height / np.tan(0.5 * fov)
    depth = pc[:, 2]
    u = 0.5 * width + focal * pc[:, 0] / depth
    v = 0.5 * height + focal * pc[:, 1] / depth
    return np.stack([u, v], axis=1), depth


def padded(points: Array, half_body: float, label_room: float) -> Array:
    """``points`` and, around each, the corners of its body (± half_body along x and z) and
    room for the label above it (-z)."""
    pts = np.asarray(points, dtype=float)
    offsets = np.array(
        [[half_body, 0, 0], [-half_body, 0, 0], [0, 0, half_body], [0, 0, -half_body - label_room]]
    )
    return np.concatenate([pts, *(pts + o for o in offsets)])


def fleet_points(points: Array, body_size: float) -> Array:
    """UAVs and ghosts at ``points`` as framing must show them: padded by half a drawn body
    (``body_size`` wide) and room for the label above each."""
    return padded(points, 0.5 * body_size, 0.2 + 0.5 * body_size)


def clip_planes(distance: float) -> tuple[float, float]:
    """(near, far) for a camera ``distance`` m from what it frames: far well beyond it (viser's
    1000 m left a framed fleet of a thousand UAVs, 1.5 km away, blank) and near in proportion,
    so the depth buffer keeps its precision."""
    return max(0.01, 1e-4 * distance), max(1000.0, 4.0 * distance)


def frame(
    points: Array,
    direction: Array,
    fov: float,
    aspect: float,
    margin: float = 0.12,
    centre_u: float = 0.5,
) -> tuple[Array, Array]:
    """(position, look_at) of a camera looking along ``direction`` (the scene's up kept up
    on screen, as viser's orbit controls do) that shows every point,
    with ``margin`` of the view free on each side. ``centre_u`` is the horizontal place on
    the canvas (0 left, 1 right) where the points are centred (the panel may cover the
    right part of the canvas)."""
    R = basis(direction)
    pc = np.asarray(points, dtype=float) @ R
    lo, hi = pc.min(axis=0), pc.max(axis=0)
    centre = 0.5 * (lo + hi)
    half_v = np.tan(0.5 * fov) * (1.0 - 2.0 * margin)
    # The points may use only the visible part of the width around centre_u.
    half_u = np.tan(0.5 * fov) * aspect * (1.0 - 2.0 * margin) * 2.0 * min(centre_u, 1 - centre_u)
    # Each point needs the camera far enough back that it fits in both half-extents (points
    # nearer the camera than the centre need more); one array op for a whole run's points.
    depth_shift = pc[:, 2] - centre[2]
    need = np.maximum(
        np.abs(pc[:, 0] - centre[0]) / half_u - depth_shift,
        np.abs(pc[:, 1] - centre[1]) / half_v - depth_shift,
    )
    distance = max(float(need.max()), 1.0)
    # Shift the look-at so the points' centre lands at centre_u on the canvas.
    shift_u = (0.5 - centre_u) * 2.0 * np.tan(0.5 * fov) * aspect * distance
    look_at = R @ np.array([centre[0] + shift_u, centre[1], centre[2]])
    position = look_at - distance * R[:, 2]
    return position, look_at


#: The views a large fleet may be framed along, the chase view first.
LARGE_FLEET_VIEWS = ("follow", "broadside", "top-down")


def widest_view(points: Array, aspect: float, names: tuple[str, ...] = LARGE_FLEET_VIEWS) -> str:
    """The preset whose framing of ``points`` spans the most of the canvas's width: a long
    formation seen along its own line (the chain of a thousand from the chase view) is a
    speck; from the side it fills the view."""
    widths = {}
    for name in names:
        preset = PRESETS[name]
        fov = float(np.radians(preset.fov_deg))
        position, _ = frame(points, preset.direction, fov, aspect, preset.margin)
        uv, _ = project(points, position, basis(preset.direction), fov, aspect, 1.0)
        widths[name] = float(np.ptp(uv[:, 0]))
    return max(names, key=lambda name: widths[name])
