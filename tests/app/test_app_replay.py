"""`formation-playground replay`: a headless Result npz becomes a standalone HTML replay."""

from __future__ import annotations

import numpy as np
import pytest

from formation_playground import load_preset, simulate
from formation_playground.app.scene.replay import frames, load_run, replay_html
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
