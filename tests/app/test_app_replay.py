"""`formation-playground replay` and the notebook's ``show()``: a headless Result becomes a
standalone HTML replay, its camera framed on the fleet and its labels sized to the formation."""

from __future__ import annotations

import numpy as np
import pytest

from formation_playground import load_preset, simulate
from formation_playground.app.scene.replay import (
    ASPECT,
    frames,
    load_run,
    replay_html,
    replay_view,
)
from formation_playground.app.scene.scene import BODY_SIZE
from formation_playground.commands.cli import main


@pytest.fixture(scope="module")
def result_npz(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("replay") / "social.npz"
    simulate(load_preset("paper-social"), duration=1.0).save(path)
    return path


def test_frames_follow_the_run(result_npz) -> None:
    scenario, arrays = load_run(result_npz)
    snaps = frames(scenario, arrays, fps=20)
    assert len(snaps) == 21  # 1 s at 20 fps, both ends
    assert snaps[-1].t == pytest.approx(1.0)
    np.testing.assert_allclose(snaps[-1].position, arrays["position"][-1])
    assert snaps[0].attitude_error.shape == (5,)


def test_replay_html_is_standalone(result_npz, tmp_path) -> None:
    scenario, arrays = load_run(result_npz)
    html = replay_html(scenario, arrays)
    assert "window.__VISER_EMBED_DATA__=" in html
    assert "ws://" not in html.split("__VISER_EMBED_DATA__")[0][-200:]
    out = tmp_path / "r.html"
    assert main(["replay", str(result_npz), "--out", str(out)]) == 0
    assert out.read_text().startswith("<!")


def test_replay_rejects_a_non_result(tmp_path, capsys) -> None:
    bad = tmp_path / "x.npz"
    np.savez(bad, a=np.zeros(3))
    assert main(["replay", str(bad), "--out", str(tmp_path / "o.html")]) == 2
    assert "not a formation-playground result" in capsys.readouterr().err


@pytest.fixture(scope="module")
def social_frames():
    result = simulate(load_preset("paper-social"))  # the whole run: UAV 5 joins, all track
    return frames(result.scenario, result.arrays())


def pinhole(position, look_at, fov, height):
    """Pixels (origin top-left) and depths of points for the camera viser builds from a
    position, a look-at point, the scene's up (-z, NED) and a vertical fov: worked out here,
    not with the app's camera maths."""
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    up = np.array([0.0, 0.0, -1.0])
    up = up - (up @ forward) * forward
    up /= np.linalg.norm(up)
    right = np.cross(forward, up)
    focal = 0.5 * height / np.tan(0.5 * fov)
    width = ASPECT * height

    def project(points):
        d = np.asarray(points) - position
        depth = d @ forward
        u = 0.5 * width + focal * (d @ right) / depth
        v = 0.5 * height - focal * (d @ up) / depth
        return np.stack([u, v], axis=-1), depth, focal

    return project, width


def test_the_replay_camera_frames_the_fleet_over_the_whole_run(social_frames) -> None:
    view = replay_view(social_frames)
    height = 520.0  # show()'s default; the framing is in proportions of the canvas
    project, width = pinhole(view.position, view.look_at, view.fov, height)
    # The replay follows ρ_f (as the playground does): the scene draws each UAV and ghost at
    # its position relative to the formation frame's origin.
    drawn = np.concatenate([
        np.concatenate([s.position, s.reference_position]) - s.formation_position
        for s in social_frames
    ])  # fmt: skip
    pixels, depth, focal = project(drawn)
    assert (depth > 0).all()
    assert (pixels >= 0).all() and (pixels[:, 0] <= width).all() and (pixels[:, 1] <= height).all()
    # framed, not lost in the view: the fleet spans at least half of the canvas one way
    span = np.ptp(pixels, axis=0) / np.array([width, height])
    assert span.max() >= 0.5, span
    # and each drawn body is at least a twentieth of the canvas's height across
    first = social_frames[0]
    _, depth0, _ = project(first.position - first.formation_position)
    assert (focal * BODY_SIZE / depth0 >= height / 20).all()


def test_replay_labels_are_sized_to_the_spacing_and_never_run_into_each_other(
    social_frames,
) -> None:
    view = replay_view(social_frames)
    references = social_frames[0].reference_position
    spacing = min(
        np.linalg.norm(references[i] - references[j])
        for i in range(len(references)) for j in range(i)
    )  # fmt: skip
    assert view.label_height is not None and 0 < view.label_height <= spacing / 4
    project, _ = pinhole(view.position, view.look_at, view.fov, 520.0)
    # Each label "UAV k" stands (bottom-centre) above its UAV, as scene.py lifts it; its box is
    # taken as 0.6 of its height wide per character, a generous width for a sans-serif face.
    lift = np.array([0.0, 0.0, -(0.25 + 0.5 * BODY_SIZE)])
    for snap in social_frames:
        pixels, depth, focal = project(snap.position - snap.formation_position + lift)
        tall = focal * view.label_height / depth
        wide = tall * 0.6 * np.array([len(f"UAV {i + 1}") for i in range(snap.n)])
        for i in range(snap.n):
            for j in range(i):
                apart_u = abs(pixels[i, 0] - pixels[j, 0]) >= 0.5 * (wide[i] + wide[j])
                # bottom-anchored: the lower label's top against the upper label's bottom
                lower, upper = (i, j) if pixels[i, 1] > pixels[j, 1] else (j, i)
                apart_v = pixels[lower, 1] - tall[lower] >= pixels[upper, 1]
                assert apart_u or apart_v, f"t = {snap.t}: labels of UAV {i + 1}, {j + 1}"
