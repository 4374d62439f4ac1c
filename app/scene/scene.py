"""The 3D scene of one fleet: bodies, ghosts, ghost lines, frame axes, graph edges, trails.

Everything is drawn from a :class:`~.snapshot.Snapshot`; nothing here knows the simulation.
Coordinates are NED as they come; the scene's up direction is -z so down is down on screen.
Moving bodies are two batched meshes (UAVs and reference ghosts) whatever n is, and every
other node is created once and updated in place. Each fleet hangs under its own frame
(``/world/fleet<k>``) placed at its drawing offset; :class:`SceneRoot` owns ``/world``, the
ground and the camera-following offset shared by the fleets.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from .. import viser_adapter
from ..session.snapshot import Snapshot
from . import quadrotor

#: The drawn width of a body (m, rotor tip to rotor tip) in single-fleet mode: larger than
#: life so a formation reads at a glance. Compare mode draws smaller bodies (panels/view.py).
BODY_SIZE = 1.07
#: Above this many UAVs only UAV 1, UAV n and the selected UAV are labelled: more labels
#: pile into an unreadable blob.
MAX_LABELS = 12
TRAIL_POINTS = 50  # samples per trail
TRAIL_SPACING = 0.1  # sim seconds between trail samples
TRAIL_REDRAW = 2  # samples between redraws of the trails (they trail by at most 0.2 s)
#: At most this many UAVs draw a trail (evenly spread over the fleet, the selected one among
#: them): 1000 trails are an unreadable blob and 49 000 segments a frame.
MAX_TRAILS = 200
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
#: Links by state (closed_loop.LIVE, STALE, DROPPED): green, amber, dark red (darker than any
#: UAV's colour, so that a dropped link never looks like a body).
LINK_COLORS = np.array([(40, 170, 70), (235, 160, 20), (140, 0, 0)], dtype=np.uint8)
#: Velocity edges are drawn this far above position edges (m, along -z) so both stay visible.
VELOCITY_EDGE_LIFT = 0.12
#: A label moves when its UAV moved more than this (m) on screen since the label was last
#: placed: well under a pixel at the playground's camera distances, and in a settled
#: formation (the camera following ρ_f) most frames then move no label at all.
LABEL_TOLERANCE = 0.005
#: Width of the line from each UAV's ghost towards the UAV, in screen pixels: a mark seen
#: from the back of a room.
GHOST_LINE_PX = 5.0
#: A fleet's title floats this far above (m, along -z) its highest reference.
TITLE_LIFT = 0.9


def colors(n: int) -> np.ndarray:
    return PALETTE[np.arange(n) % len(PALETTE)]


def fleet_colors(n: int, rgb: tuple[int, int, int]) -> np.ndarray:
    """One colour per UAV of a compare-mode fleet: the fleet's colour, slightly darker for
    higher UAV numbers so neighbours stay distinguishable."""
    shade = np.linspace(1.0, 0.7, n) if n > 1 else np.ones(1)
    return np.clip(np.asarray(rgb, dtype=float)[None, :] * shade[:, None], 0, 255).astype(np.uint8)


# Linear maps from a row-major rotation matrix (R00, R01, ..., R22) to the ten numbers of
# Shepperd's method: 4w² - 1, 4x² - 1, 4y² - 1, 4z² - 1 (the constant 1 is added after), then
# R21 - R12, R02 - R20, R10 - R01 (4wx, 4wy, 4wz) and R01 + R10, R02 + R20, R12 + R21 (4xy,
# 4xz, 4yz).
_SHEPPERD = np.zeros((9, 10))
for _col, _terms in enumerate((
    ((0, 1), (4, 1), (8, 1)), ((0, 1), (4, -1), (8, -1)), ((0, -1), (4, 1), (8, -1)),
    ((0, -1), (4, -1), (8, 1)), ((7, 1), (5, -1)), ((2, 1), (6, -1)), ((3, 1), (1, -1)),
    ((1, 1), (3, 1)), ((2, 1), (6, 1)), ((5, 1), (7, 1)),
)):  # fmt: skip
    for _index, _sign in _terms:
        _SHEPPERD[_index, _col] = _sign
_SHEPPERD_ONE = np.array([1.0, 1, 1, 1, 0, 0, 0, 0, 0, 0])
# Row k: 4 q_k (w, x, y, z) as indices into those ten numbers, when q_k is the largest.
_SHEPPERD_ROWS = np.array([[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]])


def wxyz(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: the largest of |w|, |x|, |y|, |z| from the diagonal (4 w² = 1 + R00 +
    R11 + R22, 4 x² = 1 + R00 - R11 - R22, ...), the other three from the off-diagonal sums and
    differences (R21 - R12 = 4 w x, R01 + R10 = 4 x y, ...), then normalised, so no division
    is by a small number. A few numpy calls: viser's SO3.from_matrix took 0.1 ms a call, a
    quarter of a frame's drawing at n = 5. Tested against it."""
    R = np.asarray(rotations, dtype=float)
    flat = R.reshape(-1, 9)
    ten = flat @ _SHEPPERD + _SHEPPERD_ONE
    k = np.argmax(ten[:, :4], axis=1)
    q = np.take_along_axis(ten, _SHEPPERD_ROWS[k], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(*R.shape[:-2], 4)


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


def trailed_uavs(n: int, selected: int = 0) -> np.ndarray:
    """The UAVs (0-based, sorted) that draw a trail: all up to MAX_TRAILS, else MAX_TRAILS
    spread evenly from UAV 1 to UAV n, with the selected UAV in place of its nearest."""
    if n <= MAX_TRAILS:
        return np.arange(n)
    chosen = np.unique(np.round(np.linspace(0, n - 1, MAX_TRAILS)).astype(int))
    selected = min(max(selected, 0), n - 1)
    if selected not in chosen:
        chosen[np.argmin(np.abs(chosen - selected))] = selected
        chosen = np.unique(chosen)
    return chosen


def trail_colors(base: np.ndarray, k: int) -> np.ndarray:
    """(k-1)*m segment colours (each segment's two ends) fading from the background (oldest)
    to ``base`` (m, 3), in the segment order of :func:`trail_segments`."""
    age = np.repeat(np.linspace(0.1, 1.0, k - 1), len(base))[:, None]
    col = age * np.tile(base.astype(float), (k - 1, 1)) + (1 - age) * BACKGROUND
    return np.repeat(col[:, None, :], 2, axis=1).astype(np.uint8)


def departure_text(uav: int, departure: float) -> str:
    """A label with the UAV's distance from its own reference, e.g. "UAV 1 · 16 cm"."""
    if departure < 1.0:
        return f"UAV {uav + 1} · {100 * departure:.0f} cm"
    return f"UAV {uav + 1} · {departure:.1f} m"


def label_indices(n: int, selected: int = 0) -> list[int]:
    """The UAVs (0-based) that get a label: all of them up to MAX_LABELS, else only the
    first, the last and the selected one, which stay readable however large the fleet."""
    if n <= MAX_LABELS:
        return list(range(n))
    return sorted({0, n - 1, min(max(selected, 0), n - 1)})


def departure_lines(snap: Snapshot, scale: float) -> np.ndarray:
    """(n, 2, 3): from each ghost (the UAV's own reference) along the UAV's departure from it,
    ``scale`` times as long as the departure."""
    ghost = snap.reference_position
    return np.stack([ghost, ghost + scale * (snap.position - ghost)], axis=1)


def departure_caption(options: ViewOptions) -> str:
    """What a fleet's title adds when its departure lines are drawn longer than true."""
    if not options.ghost_lines or options.departure_scale == 1.0:
        return ""
    return f" · lines to ghosts ×{options.departure_scale:g}"


def body_scale(body_size: float, vertices: np.ndarray) -> float:
    """The mesh scale that makes a body ``body_size`` m wide (rotor tip to rotor tip)."""
    span = float(np.ptp(vertices[:, 0]))
    return body_size / span


@dataclass
class ViewOptions:
    trails: bool = True
    thrust_arrows: bool = False
    labels: bool = True
    ghosts: bool = True
    edges: bool = True
    ghost_lines: bool = True
    #: The line from each ghost is drawn this many times the UAV's departure from it, so a
    #: departure of centimetres is seen at a glance (the bodies stay where they are; the
    #: fleet's title says so when it is not 1).
    departure_scale: float = 1.0
    body_size: float = BODY_SIZE  # drawn width of a body, m
    #: Height of a label's text in the scene (m), so that it scales with the fleet as the
    #: camera does; None: a fixed size on screen (the playground's camera moves and zooms).
    label_height: float | None = None


class SceneRoot:
    """``/world``, the ground grid and the following offset shared by every fleet."""

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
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
            position=(0.0, 0.0, 3.0),  # 3 m below the z = 0 flight level (NED: +z is down)
        )

    def set_follow(self, follow: bool) -> None:
        self.follow = follow
        if not follow:
            self.world.position = (0.0, 0.0, 0.0)

    def track(self, snap: Snapshot) -> None:
        """While following, keep the formation frame's origin ρ_f where the camera looks: the
        ghosts then stand still on screen and each UAV's departure from its ghost is what
        moves."""
        if self.follow:
            batch = viser_adapter.FrameBatch()
            batch.pose(self.world, -snap.formation_position)
            batch.send()

    @property
    def shift(self) -> np.ndarray:
        """Where /world currently sits (add to a scenario position to get a scene position)."""
        return np.asarray(self.world.position, dtype=float)


class FormationScene:
    """Owns the scene nodes of one fleet and redraws them from snapshots."""

    def __init__(
        self,
        scene: viser.SceneApi,
        atomic: Callable[[], AbstractContextManager[None]] | None = None,
        options: ViewOptions | None = None,
        *,
        root: str = "/world/fleet0",
        title: str = "",
        offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        color: tuple[int, int, int] | None = None,
    ) -> None:
        self.scene = scene
        self.atomic = atomic or contextlib.nullcontext
        self.options = options or ViewOptions()
        self.root, self.title, self.color = root, title, color
        self.offset = np.asarray(offset, dtype=float)
        self.vertices, self.faces = quadrotor.load()
        self.n = 0
        self.selected = 0
        self.labels: list[viser.LabelHandle] = []
        self.frame = scene.add_frame(root, show_axes=False, position=self.offset)
        small = color is not None  # compare mode: keep the frame axes from hiding UAVs
        # ρ_f: the formation frame's axes (its rotation only) and the trails (kept relative to
        # ρ_f) hang under it, so one small update a frame moves both.
        self.origin = scene.add_frame(f"{root}/origin", show_axes=False)
        self.frame_axes = scene.add_frame(
            f"{root}/origin/formation_frame",
            axes_length=0.35 if small else 0.8,
            axes_radius=0.012 if small else 0.03,
        )
        self.edge_px = 2.5 if small else None  # graph edges in screen px in compare mode
        self.frame_label = scene.add_label(
            f"{root}/origin/formation_frame/label", "F", position=(0, 0, -0.3)
        )
        # Labels are HTML overlays: under the moving /world frame they lag its motion by a
        # frame or more and drift off their UAVs. They hang under a fixed root instead and
        # carry their full scene position (following shift included) in every update.
        self.label_root = f"/labels/{root.rsplit('/', 1)[-1]}"
        self.title_label = (
            scene.add_label(
                f"{self.label_root}/title", title + departure_caption(self.options),
                position=(0, 0, -TITLE_LIFT),
                font_screen_scale=1.6, anchor="bottom-center",
            )
            if title
            else None
        )  # fmt: skip

    def set_title(self, title: str) -> None:
        """The fleet's title above it (a fleet drawn without one keeps none)."""
        self.title = title
        self._show_title()

    def _show_title(self) -> None:
        text = self.title + departure_caption(self.options)
        if self.title_label is not None and self.title_label.text != text:
            self.title_label.text = text

    # ---- structure -------------------------------------------------------------------------
    def uav_colors(self, n: int) -> np.ndarray:
        return colors(n) if self.color is None else fleet_colors(n, self.color)

    def _build(self, n: int) -> None:
        """(Re)create the per-n nodes; re-adding a name replaces the old node."""
        s, c, r = self.scene, self.uav_colors(n), self.root
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        zeros = np.zeros((n, 3))
        scale = np.full(n, body_scale(self.options.body_size, self.vertices))
        self.bodies = s.add_batched_meshes_simple(
            f"{r}/uavs", self.vertices, self.faces, ident, zeros, batched_colors=c, side="double",
            batched_scales=scale, material="toon3", cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        ghost = (0.45 * c + 0.55 * BACKGROUND).astype(np.uint8)
        self.ghosts = s.add_batched_meshes_simple(
            f"{r}/references", self.vertices, self.faces, ident, zeros, batched_colors=ghost,
            batched_scales=scale, opacity=0.5, side="double", cast_shadow=False,
            receive_shadow=False, visible=self.options.ghosts,
        )  # fmt: skip
        dummy = np.zeros((1, 2, 3))
        if self.edge_px is None:
            thick_a, thick_b, units = 0.05, 0.02, "world"
        else:
            thick_a, thick_b, units = self.edge_px, 0.6 * self.edge_px, "screen"
        self.position_edges = s.add_line_segments(
            f"{r}/graph/position", dummy, POSITION_EDGE_COLOR, thickness=thick_a,
            thickness_units=units,
        )  # fmt: skip
        self.velocity_edges = s.add_line_segments(
            f"{r}/graph/velocity", dummy, VELOCITY_EDGE_COLOR, thickness=thick_b,
            thickness_units=units,
        )  # fmt: skip
        self.links = s.add_line_segments(
            f"{r}/graph/links", dummy, LINK_COLORS[0], thickness=thick_a,
            thickness_units=units, visible=False,
        )  # fmt: skip
        # Trails are stored relative to ρ_f and hang under the frame at ρ_f: it moves them,
        # and the segments go out only when trail samples were added (every TRAIL_SPACING of
        # sim time), not with every frame.
        self.trails = s.add_line_segments(
            f"{r}/origin/trails", dummy, (200, 200, 200), thickness=0.02,
            visible=self.options.trails,
        )  # fmt: skip
        line = (60, 60, 60) if self.color is None else self.color
        self.ghost_lines = s.add_line_segments(
            f"{r}/ghost_lines", np.zeros((n, 2, 3)), line, thickness=GHOST_LINE_PX,
            thickness_units="screen", visible=self.options.ghost_lines,
        )  # fmt: skip
        self.thrust = s.add_arrows(
            f"{r}/thrust", np.zeros((n, 2, 3)), (220, 30, 30), shaft_radius=0.02,
            head_radius=0.05, visible=self.options.thrust_arrows,
        )  # fmt: skip
        self.trail_uavs = trailed_uavs(n, self.selected)
        self.trail = np.zeros((TRAIL_POINTS, len(self.trail_uavs), 3))
        self.trail_count = 0
        self.trail_t = -np.inf
        self.trail_version = 0  # counts every change of the trail (a sample, a restart)
        self.trail_sent = -1  # trail_version last drawn (-1: draw at the next frame)
        self._trail_colors: tuple[int, np.ndarray] | None = None  # (k, colours) last built
        self.n = n
        self._build_labels()

    def _build_labels(self) -> None:
        """Labels for :func:`label_indices` only; stale ones (a smaller fleet) are removed."""
        for label in self.labels:
            label.remove()
        self.label_uavs = label_indices(self.n, self.selected)
        height = self.options.label_height
        size: dict[str, Any] = (
            {} if height is None else {"font_size_mode": "scene", "font_scene_height": height}
        )
        self.labels = [
            self.scene.add_label(
                f"{self.label_root}/{i}", f"UAV {i + 1}", position=(0, 0, 0),
                visible=self.options.labels, anchor="bottom-center", **size,
            )
            for i in self.label_uavs
        ]  # fmt: skip

    def set_selected(self, uav: int) -> None:
        """The selected UAV keeps a label in a large fleet."""
        if uav == self.selected:
            return
        self.selected = uav
        if self.n and label_indices(self.n, uav) != self.label_uavs:
            self._build_labels()
        if self.n and uav not in self.trail_uavs:  # a large fleet: the new UAV's trail
            self.trail_uavs = trailed_uavs(self.n, uav)
            self.trail = np.zeros((TRAIL_POINTS, len(self.trail_uavs), 3))
            self.trail_count, self.trail_t, self._trail_colors = 0, -np.inf, None
            self.trail_version += 1
            self.trail_sent = -1

    def set_options(self, options: ViewOptions) -> None:
        size_changed = options.body_size != self.options.body_size
        label_changed = options.label_height != self.options.label_height
        self.options = options
        if self.n and label_changed:
            self._build_labels()
        if self.n:
            self.ghosts.visible = options.ghosts
            self.thrust.visible = options.thrust_arrows
            self.trails.visible = options.trails
            self.trail_sent = -1
            self.ghost_lines.visible = options.ghost_lines
            self._show_title()
            for label in self.labels:
                label.visible = options.labels
            if size_changed:
                scale = np.full(self.n, body_scale(options.body_size, self.vertices))
                self.bodies.batched_scales = scale
                self.ghosts.batched_scales = scale

    # ---- drawing ---------------------------------------------------------------------------
    def render(self, snap: Snapshot, shift: np.ndarray | None = None) -> None:
        """Draw ``snap``; ``shift`` is where /world sits (labels are placed outside it)."""
        outside = self.offset + (np.zeros(3) if shift is None else shift)
        if snap.n != self.n:
            self._build(snap.n)
        relative = snap.position[self.trail_uavs] - snap.formation_position
        # A reset: the old trail belongs to another run. A second start at t = 0 from another
        # state is one too (loading a step restarts the fleets one after the other, and a
        # sample of the state in between drew a straight streak to the new start).
        again = snap.t == self.trail_t == 0.0 and not np.array_equal(relative, self.trail[-1])
        if snap.t < self.trail_t or again:
            self.trail_count, self.trail_t = 0, -np.inf
            self.trail_version += 1
            self.trail_sent = -1  # at once
        if snap.t >= self.trail_t + TRAIL_SPACING:
            # Trails are kept in the formation frame's translation (relative to ρ_f), so they
            # show each UAV's path around its place in the formation, not a streak along x.
            self.trail = np.roll(self.trail, -1, axis=0)
            self.trail[-1] = relative
            self.trail_count += 1
            self.trail_version += 1
            self.trail_t = snap.t
        opts = self.options
        batch = viser_adapter.FrameBatch()  # one message per node (viser_adapter.FrameBatch)
        # Every quaternion of the frame in one call (bodies, ghosts, the formation frame).
        n = snap.n
        q = wxyz(np.concatenate([snap.attitude, snap.reference_attitude,
                                 snap.formation_attitude[None]]))  # fmt: skip
        batch.props(self.bodies, batched_positions=snap.position, batched_wxyzs=q[:n])
        if opts.ghosts:
            batch.props(self.ghosts, batched_positions=snap.reference_position,
                        batched_wxyzs=q[n : 2 * n])  # fmt: skip
        if opts.ghost_lines:
            batch.props(self.ghost_lines, points=departure_lines(snap, opts.departure_scale))
        batch.pose(self.origin, snap.formation_position)
        batch.pose(self.frame_axes, wxyz=q[2 * n])
        if self.title_label is not None:
            top = snap.reference_position[:, 2].min()
            batch.pose(self.title_label, outside + np.array(
                [snap.formation_position[0], snap.formation_position[1], top - TITLE_LIFT]
            ))  # fmt: skip
        none = np.zeros((0, 2, 3))
        if snap.link_states is None:
            shown = [
                self._edges(batch, self.position_edges,
                            edge_segments(snap.position, snap.position_edges)),
                self._edges(batch, self.velocity_edges,
                            edge_segments(snap.position, snap.velocity_edges, VELOCITY_EDGE_LIFT)),
                self._edges(batch, self.links, none),
            ]  # fmt: skip
        else:  # links other than ideal: one segment per pair, coloured by its state
            seg = edge_segments(snap.position, snap.link_pairs)
            shown = [
                self._edges(batch, self.position_edges, none),
                self._edges(batch, self.velocity_edges, none),
                self._edges(batch, self.links, seg),
            ]
            if shown[2][1]:
                col = LINK_COLORS[np.clip(snap.link_states, 0, 2)]
                batch.props(self.links, colors=np.repeat(col[:, None, :], 2, axis=1))
        if opts.trails:
            # A new sample goes out with every TRAIL_REDRAW-th one (trails are the largest
            # part of a frame); a restart at once.
            if self.trail_sent < 0 or self.trail_version - self.trail_sent >= TRAIL_REDRAW:
                self._draw_trails(batch, snap.n)
        if opts.thrust_arrows:
            tip = snap.position + 0.6 * snap.thrust_vector
            batch.props(self.thrust, points=np.stack([snap.position, tip], axis=1))
        texts: list[tuple[viser.LabelHandle, str]] = []
        if opts.labels:
            lift = np.array([0.0, 0.0, -0.25 - 0.5 * opts.body_size])
            # Compare mode reads out each UAV's departure from its ghost in the label.
            readout = self.color is not None
            departure = np.linalg.norm(snap.position - snap.reference_position, axis=1)
            for i, label in zip(self.label_uavs, self.labels, strict=True):
                batch.pose(label, outside + snap.position[i] + lift, tolerance=LABEL_TOLERANCE)
                if readout:
                    text = departure_text(i, float(departure[i]))
                    if label.text != text:
                        texts.append((label, text))
        with self.atomic():
            batch.send()
            for label, text in texts:
                label.text = text
            for handle, visible in shown:
                if handle.visible != visible:
                    handle.visible = visible

    def _draw_trails(self, batch: viser_adapter.FrameBatch, n: int) -> None:
        seg, _ = trail_segments(self.trail, self.trail_count)
        self.trail_sent = self.trail_version
        if not len(seg):
            # A restart: no old run's trail (one degenerate segment, colours to match).
            batch.props(self.trails, points=np.zeros((1, 2, 3)),
                        colors=np.full((1, 2, 3), 255, dtype=np.uint8))  # fmt: skip
            self._trail_colors = None
            return
        k = len(seg) // len(self.trail_uavs) + 1
        if self._trail_colors is None or self._trail_colors[0] != k:
            base = self.uav_colors(n)[self.trail_uavs]
            self._trail_colors = (k, trail_colors(base, k))
            batch.props(self.trails, colors=self._trail_colors[1])
        batch.props(self.trails, points=seg)

    def _edges(
        self, batch: viser_adapter.FrameBatch, handle: viser.LineSegmentsHandle, seg: np.ndarray
    ) -> tuple[viser.LineSegmentsHandle, bool]:
        """Queue the edges' segments; (the handle, whether it is to be shown)."""
        visible = self.options.edges and len(seg) > 0
        if visible:
            batch.props(handle, points=seg)
        return handle, visible
