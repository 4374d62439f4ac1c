"""The quadrotor body mesh (body frame FRD: x forward, y right, z down; thrust along -z).

The mesh ships as ``static/quadrotor.obj``; :func:`build` regenerates it (``python -m
formation_playground.app.scene.quadrotor`` rewrites the file).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

ARM = 0.32  # m, centre to rotor
ROTOR_RADIUS = 0.13
ROTOR_HEIGHT = -0.05  # rotors sit above the arms (up is -z)


def _box(center: np.ndarray, half: np.ndarray, yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    v = signs * half
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    v = v @ rot.T + center
    f = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ]
    )  # fmt: skip
    return v, f


def _disc(center: np.ndarray, radius: float, thickness: float, k: int = 16):
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    ring = np.stack([np.cos(a) * radius, np.sin(a) * radius, np.zeros(k)], 1)
    lift = np.array([0.0, 0.0, thickness / 2])
    top, bottom = ring + center - lift, ring + center + lift
    v = np.concatenate([top, bottom, [center - lift], [center + lift]])
    ct, cb = 2 * k, 2 * k + 1
    faces = []
    for i in range(k):
        j = (i + 1) % k
        faces += [[i, j, k + j], [i, k + j, k + i], [ct, j, i], [cb, k + i, k + j]]
    return v, np.array(faces)


def build() -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangle faces (F, 3) of an X-configuration quadrotor."""
    parts = [_box(np.zeros(3), np.array([0.09, 0.06, 0.03]))]
    for yaw in (np.pi / 4, 3 * np.pi / 4):
        parts.append(_box(np.zeros(3), np.array([ARM, 0.015, 0.012]), yaw))
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        c = np.array([sx * ARM / np.sqrt(2), sy * ARM / np.sqrt(2), ROTOR_HEIGHT])
        parts.append(_disc(c, ROTOR_RADIUS, 0.01))
    # A nose marks body +x, so the heading reads at a glance.
    parts.append(_box(np.array([0.14, 0.0, 0.0]), np.array([0.05, 0.02, 0.02])))
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32)


def to_obj(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = ["# quadrotor body, FRD body frame, metres"]
    lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def parse_obj(text: str) -> tuple[np.ndarray, np.ndarray]:
    verts, faces = [], []
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            faces.append([int(p.split("/")[0]) - 1 for p in parts[1:4]])
    return np.array(verts, np.float32), np.array(faces, np.uint32)


def load() -> tuple[np.ndarray, np.ndarray]:
    """The shipped mesh from ``formation_playground.static``."""
    text = resources.files("formation_playground.static").joinpath("quadrotor.obj").read_text()
    return parse_obj(text)


if __name__ == "__main__":
    target = Path(str(resources.files("formation_playground.static"))) / "quadrotor.obj"
    target.write_text(to_obj(*build()))
    print(f"wrote {target}")
