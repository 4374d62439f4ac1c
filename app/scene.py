"""The 3D scene of one session: bodies, ghosts, frame axes, graph edges, trails, thrust.

Everything is drawn from a :class:`~.snapshot.Snapshot`; nothing here knows the simulation.
Coordinates are NED as they come; the scene's up direction is -z so down is down on screen.
Moving bodies are two batched meshes (UAVs and reference ghosts) whatever n is, and every
other node is created once and updated in place.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as vtf

from . import quadrotor
from .snapshot import Snapshot

#: Bodies are drawn this much larger than life so a formation reads at a glance.
BODY_SCALE = 1.5
#: Per-UAV labels are drawn for at most this many UAVs (each is its own scene node).
MAX_LABELS = 20
TRAIL_POINTS = 50  # samples per trail
TRAIL_SPACING = 0.1  # sim seconds between trail samples
PALETTE = np.array(
    [
        [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
        [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
    ],
    dtype=np.uint8,
)  # fmt: skip
BACKGROUND = np.array([255, 255, 255], dtype=float)
POSITION_EDGE_COLOR = (30, 60, 160)
VELOCITY_EDGE_COLOR = (240, 140, 0)
#: Velocity edges are drawn this far above position edges (m, along -z) so both stay visible.
VELOCITY_EDGE_LIFT = 0.12


def colors(n: int) -> np.ndarray:
    return PALETTE[np.arange(n) % len(PALETTE)]


def wxyz(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices (..., 3, 3)."""
    return np.asarray(vtf.SO3.from_matrix(rotations).wxyz, dtype=float)


def edge_segments(position: np.ndarray, edges: np.ndarray, lift: float = 0.0) -> np.ndarray:
    """(E, 2, 3) segments between the UAVs of each edge, lifted along -z by ``lift``."""
    if len(edges) == 0:
        return np.zeros((0, 2, 3))
    seg = np.stack([position[edges[:, 0]], position[edges[:, 1]]], axis=1)
    seg[..., 2] -= lift
    return seg


def trail_segments(trail: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments of (K, n, 3) trails (the oldest first, ``count`` valid) and fading weights."""
    k = min(count, len(trail))
    if k < 2:
        return np.zeros((0, 2, 3)), np.zeros((0,))
    pts = trail[-k:]
    seg = np.stack([pts[:-1], pts[1:]], axis=2).reshape(-1, 2, 3)  # (k-1)*n segments
    age = np.repeat(np.linspace(0.1, 1.0, k - 1), pts.shape[1])  # 1 = newest
    return seg, age


@dataclass
class ViewOptions:
    trails: bool = True
    thrust_arrows: bool = False
    labels: bool = True
    ghosts: bool = True
    edges: bool = True


class FormationScene:
    """Owns the scene nodes of one session and redraws them from snapshots."""

    def __init__(
        self,
        scene: viser.SceneApi,
        atomic: Callable[[], AbstractContextManager[None]] | None = None,
        options: ViewOptions | None = None,
    ) -> None:
        self.scene = scene
        self.atomic = atomic or contextlib.nullcontext
        self.options = options or ViewOptions()
        self.vertices, self.faces = quadrotor.load()
        self.n = 0
        self.follow = True
        scene.set_up_direction("-z")
        # Everything hangs under /world, so following the formation is one offset per frame
        # instead of a camera fight with the user's orbit controls.
        self.world = scene.add_frame("/world", show_axes=False)
        scene.add_grid(
            "/world/ground",
            width=200.0,
            height=200.0,
            plane="xy",
            cell_size=1.0,
            section_size=5.0,
            infinite_grid=True,
            position=(0.0, 0.0, 2.0),  # 2 m below the z = 0 flight level (NED: +z is down)
        )
        self.frame_axes = scene.add_frame(
            "/world/formation_frame", axes_length=0.8, axes_radius=0.03
        )
        self.frame_label = scene.add_label(
            "/world/formation_frame/label", "F", position=(0, 0, -0.3)
        )

    # ---- structure -------------------------------------------------------------------------
    def _build(self, n: int) -> None:
        """(Re)create the per-n nodes; re-adding a name replaces the old node."""
        s, c = self.scene, colors(n)
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        zeros = np.zeros((n, 3))
        self.bodies = s.add_batched_meshes_simple(
            "/world/uavs", self.vertices, self.faces, ident, zeros, batched_colors=c, side="double",
            batched_scales=np.full(n, BODY_SCALE), material="toon3", cast_shadow=False,
            receive_shadow=False,
        )  # fmt: skip
        ghost = (0.45 * c + 0.55 * BACKGROUND).astype(np.uint8)
        self.ghosts = s.add_batched_meshes_simple(
            "/world/references", self.vertices, self.faces, ident, zeros, batched_colors=ghost,
            batched_scales=np.full(n, BODY_SCALE),
            opacity=0.35, side="double", cast_shadow=False, receive_shadow=False,
            visible=self.options.ghosts,
        )  # fmt: skip
        dummy = np.zeros((1, 2, 3))
        self.position_edges = s.add_line_segments(
            "/world/graph/position", dummy, POSITION_EDGE_COLOR, thickness=0.05
        )
        self.velocity_edges = s.add_line_segments(
            "/world/graph/velocity", dummy, VELOCITY_EDGE_COLOR, thickness=0.02
        )
        self.trails = s.add_line_segments("/world/trails", dummy, (200, 200, 200), thickness=0.02)
        self.thrust = s.add_arrows(
            "/world/thrust", np.zeros((n, 2, 3)), (220, 30, 30), shaft_radius=0.02,
            head_radius=0.05, visible=self.options.thrust_arrows,
        )  # fmt: skip
        self.labels = [
            s.add_label(f"/world/labels/{i}", f"UAV {i + 1}", position=(0, 0, 0))
            for i in range(min(n, MAX_LABELS))
        ]
        self.trail = np.zeros((TRAIL_POINTS, n, 3))
        self.trail_count = 0
        self.trail_t = -np.inf
        self.n = n

    def set_options(self, options: ViewOptions) -> None:
        self.options = options
        if self.n:
            self.ghosts.visible = options.ghosts
            self.thrust.visible = options.thrust_arrows
            self.trails.visible = options.trails
            for label in self.labels:
                label.visible = options.labels

    # ---- drawing ---------------------------------------------------------------------------
    def set_follow(self, follow: bool) -> None:
        self.follow = follow
        if not follow:
            self.world.position = (0.0, 0.0, 0.0)

    def render(self, snap: Snapshot) -> None:
        if snap.n != self.n:
            self._build(snap.n)
        if snap.t < self.trail_t:  # a reset: the old trail belongs to another run
            self.trail_count, self.trail_t = 0, -np.inf
        if snap.t >= self.trail_t + TRAIL_SPACING:
            self.trail = np.roll(self.trail, -1, axis=0)
            self.trail[-1] = snap.position
            self.trail_count += 1
            self.trail_t = snap.t
        opts = self.options
        with self.atomic():
            if self.follow:  # the formation's centroid stays where the camera looks
                self.world.position = -snap.position.mean(axis=0)
            self.bodies.batched_positions = snap.position
            self.bodies.batched_wxyzs = wxyz(snap.attitude)
            if opts.ghosts:
                self.ghosts.batched_positions = snap.reference_position
                self.ghosts.batched_wxyzs = wxyz(snap.reference_attitude)
            self.frame_axes.position = snap.formation_position
            self.frame_axes.wxyz = wxyz(snap.formation_attitude)
            self._edges(self.position_edges, edge_segments(snap.position, snap.position_edges))
            self._edges(
                self.velocity_edges,
                edge_segments(snap.position, snap.velocity_edges, VELOCITY_EDGE_LIFT),
            )
            if opts.trails:
                seg, age = trail_segments(self.trail, self.trail_count)
                if len(seg):
                    base = np.tile(colors(snap.n).astype(float), (len(seg) // snap.n, 1))
                    col = age[:, None] * base + (1 - age[:, None]) * BACKGROUND
                    self.trails.points = seg
                    self.trails.colors = np.repeat(col[:, None, :], 2, axis=1).astype(np.uint8)
            if opts.thrust_arrows:
                tip = snap.position + 0.6 * snap.thrust_vector
                self.thrust.points = np.stack([snap.position, tip], axis=1)
            if opts.labels:
                for i, label in enumerate(self.labels):
                    label.position = snap.position[i] + np.array([0.0, 0.0, -0.35])

    def _edges(self, handle: viser.LineSegmentsHandle, seg: np.ndarray) -> None:
        visible = self.options.edges and len(seg) > 0
        if visible:
            handle.points = seg
        if handle.visible != visible:
            handle.visible = visible
