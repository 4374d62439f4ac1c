"""``replay`` reads an npz as untrusted input. Each broken file gives one clean
line and exit 2, and no output or temporary file is left behind."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import support
from formation_playground import simulate
from formation_playground.commands.cli import main
from formation_playground.results.result import ARRAYS


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "good.npz"
    simulate(support.scenario(duration=1.0, output_dt=0.1)).save(path)
    return path


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_npz(path: Path, arrays: dict) -> Path:
    np.savez(path, **arrays)
    return path


def replay(tmp_path: Path, npz: Path, capsys) -> str:
    out = tmp_path / "out" / "replay.html"
    out.parent.mkdir(exist_ok=True)
    assert main(["replay", str(npz), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("error: ")
    assert list(out.parent.iterdir()) == []  # no HTML, no .tmp
    return err


def test_good_file_replays(tmp_path, good, capsys) -> None:
    out = tmp_path / "r.html"
    assert main(["replay", str(good), "--out", str(out)]) == 0
    assert out.read_text().startswith("<!")


def test_empty_random_and_truncated_files(tmp_path, good, capsys) -> None:
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    assert "the file is empty" in replay(tmp_path, empty, capsys)
    noise = tmp_path / "noise.npz"
    noise.write_bytes(np.random.default_rng(0).bytes(5000))
    err = replay(tmp_path, noise, capsys)
    assert "not an npz file" in err and "pickled" not in err
    data = good.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 100):
        short = tmp_path / f"cut{cut}.npz"
        short.write_bytes(data[:cut])
        err = replay(tmp_path, short, capsys)
        assert "not an npz file" in err or "corrupt or truncated" in err or "truncated" in err


def test_missing_key_wrong_shape_zero_samples_and_uav_mismatch(tmp_path, good, capsys) -> None:
    base = arrays_of(good)
    missing = {k: v for k, v in base.items() if k != "p_e"}
    assert "missing 'p_e'" in replay(tmp_path, write_npz(tmp_path / "m.npz", missing), capsys)
    wrong = {**base, "thrust": base["thrust"][:, :, None]}
    err = replay(tmp_path, write_npz(tmp_path / "w.npz", wrong), capsys)
    assert "thrust has shape" in err
    zero = {k: (v[:0] if k in ARRAYS else v) for k, v in base.items()}
    assert "no samples" in replay(tmp_path, write_npz(tmp_path / "z.npz", zero), capsys)
    fewer = {k: (v[:, :2] if k in ARRAYS and v.ndim >= 2 and v.shape[1] == 3 and
                 k not in ("formation_position", "formation_attitude") else v)
             for k, v in base.items()}  # fmt: skip
    fewer["thrust"] = base["thrust"][:, :2]
    err = replay(tmp_path, write_npz(tmp_path / "n.npz", fewer), capsys)
    assert "has 2 UAVs, its scenario 3" in err


def test_nan_positions_and_non_monotonic_time(tmp_path, good, capsys) -> None:
    base = arrays_of(good)
    pos = base["position"].copy()
    pos[4, 1, 2] = np.nan
    err = replay(tmp_path, write_npz(tmp_path / "nan.npz", {**base, "position": pos}), capsys)
    assert "position contains NaN or infinity (sample 4)" in err
    t = base["t"].copy()
    t[5], t[6] = t[6], t[5]
    err = replay(tmp_path, write_npz(tmp_path / "t.npz", {**base, "t": t}), capsys)
    assert "times do not increase" in err


def test_pickled_data_and_a_bad_scenario(tmp_path, good, capsys) -> None:
    base = arrays_of(good)
    objects = {**base, "thrust": np.array([{"a": 1}] * 3, dtype=object)}
    err = replay(tmp_path, write_npz(tmp_path / "o.npz", objects), capsys)
    assert "pickled" in err
    scenario = json.loads(str(base["scenario"]))
    scenario["uavs"][0]["mass"] = float("nan")
    bad = {**base, "scenario": np.array(json.dumps(scenario))}
    err = replay(tmp_path, write_npz(tmp_path / "s.npz", bad), capsys)
    assert "uavs.0.mass: Input should be a finite number" in err


def _bomb(path: Path, base: dict, shape: tuple, payload: int) -> Path:
    """An npz whose ``position`` declares ``shape`` and holds ``payload`` zero bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, value in base.items():
            if name != "position":
                buf = io.BytesIO()
                np.lib.format.write_array(buf, value, allow_pickle=False)
                z.writestr(f"{name}.npy", buf.getvalue())
        with z.open("position.npy", "w", force_zip64=True) as fh:
            header = {"descr": "<f8", "fortran_order": False, "shape": shape}
            np.lib.format.write_array_header_2_0(fh, header)
            for _ in range(payload // 2**20):
                fh.write(bytes(2**20))
    return path


def test_a_zip_bomb_is_refused_before_it_inflates(tmp_path, good) -> None:
    from formation_playground.results.result_file import ResultFileError, read_result

    base = arrays_of(good)
    limit = 16 * 2**20  # the default is 2 GiB; a small limit keeps the test fast
    bomb = _bomb(tmp_path / "bomb.npz", base, (2**21, 3, 3), 64 * 2**20)  # 64 MiB of zeros
    assert bomb.stat().st_size < 2**20  # it compresses to almost nothing
    with pytest.raises(ResultFileError, match=r"would inflate to .* GiB, above the limit"):
        read_result(bomb, max_bytes=limit)
    # a header that lies: a huge shape over a small payload, found before any allocation
    liar = _bomb(tmp_path / "liar.npz", base, (2**40, 3, 3), 0)
    with pytest.raises(ResultFileError, match=r"its arrays would need .* GiB"):
        read_result(liar, max_bytes=limit)


def test_replay_refuses_a_bomb_by_default(tmp_path, good, capsys) -> None:
    liar = _bomb(tmp_path / "liar.npz", arrays_of(good), (2**40, 3, 3), 0)  # 2e14 samples
    err = replay(tmp_path, liar, capsys)
    assert "GiB" in err and "refused" in err


def test_a_full_disk_leaves_no_temporary_file(tmp_path, good, capsys, monkeypatch) -> None:
    import errno
    import os

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    err = replay(tmp_path, good, capsys)  # asserts exit 2 and an empty output folder
    assert "No space left on device" in err
