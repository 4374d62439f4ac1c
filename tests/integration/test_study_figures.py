"""The figure commands write valid PNG files of sensible size and shape."""

from __future__ import annotations

import struct
from pathlib import Path

import matplotlib.image as mpimg
import pytest

from formation_playground.commands.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the IHDR chunk, after checking the signature."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def check_png(path: Path, min_width: int, max_bytes: int = 400_000) -> None:
    width, height = png_size(path)
    assert min_width <= width <= 3000 and 300 <= height <= 2000, (width, height)
    assert 10_000 < path.stat().st_size <= max_bytes
    image = mpimg.imread(path)  # decodes: the file is complete, not just a header
    assert image.shape[:2] == (height, width)
    assert image[..., :3].std() > 0.05  # something is drawn, not a blank canvas


def test_figure_paper_writes_three_pngs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        ["figure", "paper", "--out", str(tmp_path), "--duration", "2", "--output-dt", "0.1"]
    )
    assert code == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig1-nonsocial.png", "fig2-social.png", "paper-errors.png"]
    for name in names[:2]:
        check_png(tmp_path / name, min_width=1200)  # three panels side by side
        w, h = png_size(tmp_path / name)
        assert w > 2 * h
    check_png(tmp_path / "paper-errors.png", min_width=800)
    w, h = png_size(tmp_path / "paper-errors.png")
    assert h > w * 0.6  # two columns, three rows
    assert "wrote" in capsys.readouterr().out


def test_figure_baseline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["figure", "baseline", "--out", str(tmp_path), "--duration", "0.6"])
    assert code == 0
    check_png(tmp_path / "baseline-linear.png", min_width=800)
    out = capsys.readouterr().out
    assert "linear σ (baseline): run diverged" in out and "f_d3" in out


def test_figure_bad_out_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["figure", "paper", "--out", str(tmp_path / "no" / "such")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["figure", "paper", "--out", str(tmp_path), "--duration", "-1"]) == 2
    assert "duration" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing half-written
