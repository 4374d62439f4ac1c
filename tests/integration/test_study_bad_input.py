"""``sweep`` and ``montecarlo`` refuse bad input with one clean line, exit 2,
before any run."""

from __future__ import annotations

import pytest

from formation_playground.commands.cli import main


def fails(argv: list[str], capsys) -> str:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a bad flag value
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err
    return err


def test_sweep_bad_inputs(tmp_path, capsys) -> None:
    out = ["--out", str(tmp_path / "sw"), "--workers", "1", "--quiet"]
    latin = tmp_path / "g.json"
    latin.write_bytes('{"topology": ["chäin"]}'.encode("latin-1"))
    assert "not UTF-8" in fails(["sweep", "--grid", str(latin), *out], capsys)
    deep = tmp_path / "deep.json"
    deep.write_text('{"a":' * 3000 + "1" + "}" * 3000)
    assert "nested deeper" in fails(["sweep", "--grid", str(deep), *out], capsys)
    scenario = tmp_path / "s.json"
    scenario.write_bytes(b"\xff\xfe{}")
    assert "not UTF-8" in fails(["sweep", str(scenario), "--alpha-beta", "1", *out], capsys)
    err = fails(["sweep", "--alpha-beta", "1,2", "--timeout", "nan", *out], capsys)
    assert "--timeout" in err and "finite" in err
    err = fails(["sweep", "--alpha-beta", "1,nan", *out], capsys)
    assert "alpha_beta.1: Input should be a finite number" in err
    err = fails(["sweep", "--alpha-beta", "1", "--out", "/dev/null/sw", "--workers", "1"], capsys)
    assert "--out" in err
    assert not (tmp_path / "sw").exists() or not any((tmp_path / "sw").iterdir())


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--inertia", "1,inf"], "inertia.1: Input should be a finite number"),
        (["--mass=1e308,1e308"], "mass.0: Input should be less than or equal to 10000"),
        (["--mass=nan,1"], "mass.0: Input should be a finite number"),
        (["--timeout", "nan"], "--timeout"),
        (["--position-radius", "inf"], "--position-radius"),
        (["--duration", "-1"], "--duration"),
    ],
)
def test_montecarlo_bad_inputs(tmp_path, capsys, flags, message) -> None:
    argv = ["montecarlo", "-n", "1", "--workers", "1", "--quiet", "--out", str(tmp_path / "mc")]
    err = fails([*argv, *flags], capsys)
    assert message in err
    assert "pydantic" not in err and "errors.pydantic.dev" not in err  # no raw pydantic dump
