"""Bad input and the exit codes: bad input gets one clean line naming the field.

Everything runs the CLI's ``main()`` in-process (as a user's command line would, without a
process per case) and reads stderr: no traceback, the field's name, exit 2 (3 for a diverging
run, 1 only for a bug).
"""

from __future__ import annotations

import copy
import json
import os
import stat
from pathlib import Path

import pytest

import support
from formation_playground import Scenario, ScenarioError
from formation_playground.commands.cli import main
from formation_playground.scenario import presets


def preset_data(name: str = "paper-social") -> dict:
    return json.loads(presets.text(name))


def put(data: dict, path: tuple, value: object) -> dict:
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def run_file(tmp_path: Path, data: object, *args: str, capsys) -> tuple[int, str]:
    f = tmp_path / "s.json"
    f.write_text(json.dumps(data) if not isinstance(data, str) else data)
    code = main(["run", str(f), "--quiet", *args])
    return code, capsys.readouterr().err


NAN, INF = float("nan"), float("inf")

# Item 6: NaN or inf anywhere is refused at validation, naming the field.
NON_FINITE = [
    (("uavs", 0, "shape"), [NAN, 0, 0], "uavs.0.shape.0"),
    (("uavs", 4, "initial"), {"position": [0, INF, 0]}, "uavs.4.initial.position.1"),
    (("uavs", 4, "initial"), {"velocity": [0, 0, NAN]}, "uavs.4.initial.velocity.2"),
    (("uavs", 1, "initial"), {"angular_velocity": [NAN, 0, 0]}, "angular_velocity.0"),
    (("controller", "k"), [NAN, 1.0, 1.1], "controller.k.0"),
    (("controller", "K_omega"), [1.0, INF, 1.0], "controller.K_omega.1"),
    (("uavs", 2, "inertia"), [1.0, 1.0, NAN], "uavs.2.inertia.2"),
    (("uavs", 2, "mass"), NAN, "uavs.2.mass"),
    (("formation", "velocity"), [INF, 0, 0], "formation.line.velocity.0"),
    (("formation", "origin"), [0, NAN, 0], "formation.line.origin.1"),
    (("formation", "breathing"), {"phase": NAN}, "breathing.phase"),
    (("duration",), INF, "duration"),
    (("gravity",), NAN, "gravity"),
]


@pytest.mark.parametrize(("path", "value", "field"), NON_FINITE)
def test_non_finite_numbers_are_refused_naming_the_field(tmp_path, capsys, path, value, field):
    code, err = run_file(tmp_path, put(preset_data(), path, value), capsys=capsys)
    assert code == 2
    assert field in err and "finite number" in err
    assert "Traceback" not in err and "diverged" not in err


# Item 7: absurd magnitudes are refused by physically meaningful bounds.
ABSURD = [
    (("formation", "velocity"), [1e308, 0, 0], "formation.line.velocity.0"),
    (("controller", "K_omega"), [1e308, 1, 1], "controller.K_omega.0"),
    (("controller", "k"), [1e308, 1.0, 1.1], "controller.k.0"),
    (("uavs", 0, "inertia"), [1e-300, 1, 1], "inertia"),
    (("uavs", 0, "initial"), {"position": [1e308, 0, 0]}, "uavs.0.initial.position.0"),
    (("formation", "breathing"), {"amplitude": 0.1, "period": 1e-300}, "breathing.period"),
    (("integrator",), {"method": "dop853", "rtol": 1e-300, "atol": 1e-300}, "integrator.rtol"),
    (("integrator",), {"method": "rk4", "dt": 1e-9}, "integrator.dt"),
    (("output_dt",), 1e-9, "output_dt"),
]


@pytest.mark.parametrize(("path", "value", "field"), ABSURD)
def test_absurd_magnitudes_are_refused_by_bounds(tmp_path, capsys, path, value, field):
    code, err = run_file(tmp_path, put(preset_data(), path, value), capsys=capsys)
    assert code == 2, err
    assert field in err and "Traceback" not in err


def test_circle_rate_and_hundred_thousand_digit_integer(tmp_path, capsys) -> None:
    circle = put(json.loads(presets.text("circle")), ("formation", "angular_velocity"), 1e150)
    code, err = run_file(tmp_path, circle, capsys=capsys)
    assert code == 2 and "formation.circle.angular_velocity" in err
    text = json.dumps(put(preset_data(), ("position_edges",), [[0, 12345]]))
    code, err = run_file(tmp_path, text.replace("12345", "1" * 100_000), capsys=capsys)
    assert code == 2 and "not valid JSON" in err and "digits" in err  # an integer
    text = json.dumps(put(preset_data(), ("duration",), 12345))
    code, err = run_file(tmp_path, text.replace("12345", "1" * 100_000 + ".0"), capsys=capsys)
    assert code == 2 and "duration: Input should be a finite number" in err  # a float: inf


def test_messages_count_uavs_from_one_and_edges_by_index(tmp_path, capsys) -> None:
    bad = put(preset_data(), ("uavs", 3, "mass"), -1.0)
    code, err = run_file(tmp_path, bad, capsys=capsys)
    assert code == 2 and "uavs.3.mass" in err and "(UAV 4)" in err
    bad = put(preset_data(), ("position_edges",), [[0, 9]])
    code, err = run_file(tmp_path, bad, capsys=capsys)
    assert code == 2 and "index 9 does not exist" in err and "0-based" in err


# Item 8: files the loader cannot read.
def test_unreadable_files_give_one_clean_line(tmp_path, capsys) -> None:
    f = tmp_path / "latin1.json"
    f.write_bytes(presets.text("paper-social").replace("paper", "p\xe4per").encode("latin-1"))
    assert main(["run", str(f)]) == 2
    assert "not UTF-8" in capsys.readouterr().err
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 5000 + "]" * 5000)
    assert main(["run", str(deep)]) == 2
    assert "nested deeper" in capsys.readouterr().err
    assert main(["run", str(tmp_path)]) == 2  # a directory
    assert "is a directory" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


# Item 2: special files as --out; the umask; writability before the run.
def test_out_refuses_special_files(tmp_path, capsys) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    target = tmp_path / "target.npz"
    target.write_bytes(b"keep me")
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    for out, kind in (("/dev/null", "a device"), (fifo, "a FIFO"), (link, "a symbolic link"),
                      (tmp_path, "a directory")):  # fmt: skip
        assert main(["run", "--preset", "paper-social", "--quiet", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert kind in err and "only a regular file is replaced" in err
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink()
    assert target.read_bytes() == b"keep me"


def test_out_is_written_with_the_umask(tmp_path, capsys) -> None:
    old = os.umask(0o022)
    try:
        out = tmp_path / "r.npz"
        assert main(["run", "--preset", "paper-social", "--quiet", "--out", str(out)]) == 0
        assert stat.S_IMODE(out.stat().st_mode) == 0o644
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]


def test_a_write_failure_is_a_clean_message_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import errno

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    out = tmp_path / "r.npz"
    assert main(["run", "--preset", "paper-social", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and "nothing was written" in err
    assert list(tmp_path.iterdir()) == []


def test_out_folder_is_checked_before_the_run(tmp_path, capsys) -> None:
    out = tmp_path / "no" / "r.npz"
    assert main(["run", "--preset", "paper-social", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "formation time" not in err  # nothing ran


# Exit codes: 3 for a divergence, 1 only for a bug (one line; the traceback with --debug).
def test_divergence_exits_3(tmp_path, capsys) -> None:
    data = put(preset_data(), ("controller", "sigma"), {"kind": "linear", "k0": 1.0})
    data["uavs"][4]["initial"] = {"position": [-40, -20, 10]}
    code, err = run_file(tmp_path, data, capsys=capsys)
    assert code == 3 and "diverged" in err and "UAV" in err and "no output" in err


def test_a_bug_exits_1_with_one_line_and_the_traceback_only_with_debug(monkeypatch, capsys):
    from formation_playground.results import metrics

    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(metrics, "compute", broken)
    assert main(["run", "--preset", "paper-social", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: boom" in err and "please report" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["--debug", "run", "--preset", "paper-social", "--quiet"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_flags_refuse_non_finite_numbers(capsys) -> None:
    for argv in (["run", "--preset", "paper-social", "--duration", "nan"],
                 ["run", "--preset", "paper-social", "--duration", "inf"],
                 ["replay", "x.npz", "--fps", "nan"]):  # fmt: skip
        assert main(argv) == 2
        assert "finite number" in capsys.readouterr().err


def test_presets_and_data_files_still_validate() -> None:
    for name in presets.names():
        presets.load_preset(name)
    for f in support.DATA.glob("*.json"):
        Scenario.from_file(f)
    with pytest.raises(ScenarioError):
        presets.load_preset("no-such-preset")


# Special files as input: refused before they are opened (a FIFO once hung run, check, serve).
def _main_within(argv: list[str], seconds: float, unblock: Path | None = None) -> int:
    """main(argv) in a thread: if it has not returned after ``seconds``, opening ``unblock``
    (a FIFO) for writing releases a reader stuck on it, and the test fails."""
    import threading

    box: dict[str, int] = {}
    worker = threading.Thread(target=lambda: box.update(code=main(argv)), daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        if unblock is not None:
            with open(unblock, "w"):  # the reader gets end of file and goes on
                pass
        worker.join(30)
        pytest.fail(f"{argv[0]} blocked on {argv}")
    return box["code"]


@pytest.mark.parametrize(
    "command",
    [
        ["run", "{}", "--quiet"],
        ["check", "{}", "--quiet"],
        ["serve", "{}"],
        ["sweep", "{}", "--alpha-beta", "1", "--quiet", "--out", "{out}"],
        ["sweep", "--grid", "{}", "--quiet", "--out", "{out}"],
    ],
    ids=["run", "check", "serve", "sweep", "sweep-grid"],
)
def test_a_fifo_or_a_device_as_input_is_refused_without_reading_it(tmp_path, capsys, command):
    fifo = tmp_path / "scenario.json"
    os.mkfifo(fifo)
    for source, kind in ((fifo, "a FIFO"), (Path("/dev/zero"), "a device")):
        argv = [a.format(str(source), out=tmp_path / "out") for a in command]
        code = _main_within(argv, 20, fifo)
        captured = capsys.readouterr()
        assert code == 2, captured
        assert f"is {kind}, not a regular file" in captured.out + captured.err


# Text from files reaches the terminal escaped: no escape sequence, bell or forged line.
def test_text_from_a_file_is_printed_with_its_control_characters_escaped(tmp_path, capsys):
    data = preset_data()
    data["name"] = "evil\x1b[2J\x07\nforged line"
    data["duration"] = 0.5
    f = tmp_path / "s.json"
    f.write_text(json.dumps(data))
    assert main(["run", str(f), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "forged line" in out
    assert "evil\\x1b[2J\\x07\\nforged line: 5 UAVs" in out
    data["\x1b]0;title\x07"] = 1  # an unknown key, quoted in the error
    f.write_text(json.dumps(data))
    assert main(["run", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\x07" not in err
    assert "\\x1b]0;title\\x07: Extra inputs are not permitted" in err
    out_dir = tmp_path / "sweep"
    del data["\x1b]0;title\x07"]
    f.write_text(json.dumps(data))
    argv = ["sweep", str(f), "--alpha-beta", "1", "--workers", "1", "--quiet", "--no-figures",
            "--out", str(out_dir)]  # fmt: skip
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "\x1b" not in captured.err + captured.out and "evil\\x1b[2J" in captured.err


def test_printable_escapes_what_a_terminal_acts_on_and_keeps_the_rest():
    from formation_playground.errors import printable, printable_lines

    assert printable("paper-social α=β 中文 tab") == "paper-social α=β 中文 tab"
    assert printable("a\x1b[31mb\x07c\nd\re\tf") == "a\\x1b[31mb\\x07c\\nd\\re\\tf"
    assert printable("\x9b\x7f") == "\\x9b\\x7f"  # C1 CSI and DEL
    assert printable("\u202eevil\u2028") == "\\u202eevil\\u2028"  # bidi override, line sep.
    assert printable(os.fsdecode(b"latin-\xff")) == "latin-\\xff"  # a byte that is not UTF-8
    assert printable_lines("one\x1b\ntwo") == "one\\x1b\ntwo"
