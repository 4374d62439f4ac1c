"""Property-based (hypothesis): mutated preset files never crash ``run`` or the GUI's validation.

Each example takes a preset's JSON and mutates it: a number becomes NaN, infinite, huge, tiny,
zero or negative; a value changes type; a field is dropped; a list element or a key is
duplicated; the edge lists are broken. ``run`` (the CLI's ``main()``, in-process) must then exit
0, 2 or 3 with no traceback and no "internal error", within a bounded time, leave no partial or
temporary file, and write no NaN in a result. The same mutated data through the GUI's
validation path (``app.validation.validate``) must give a Scenario or a ScenarioError, nothing
else; and any value sent for a control is accepted within its range or refused with a reason.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from formation_playground import ScenarioError
from formation_playground.commands.cli import main
from formation_playground.scenario import presets

PRESETS = presets.names()
NUMBERS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -1e-300, 0.0, -1.0, 1e6,
           1e-9, 10**30, 3.5, 1e4]  # fmt: skip
OTHER_TYPES = ["abc", None, [], {}, True, [1, 2], {"a": 1}, "NaN", [[0, 1]]]
#: Per example: the run is shortened and its steps bounded, so every example is quick; the
#: mutated file is still validated whole (a bad duration in it is still refused).
RUN_FLAGS = ["--duration", "1.5", "--max-steps", "200000", "--quiet"]


def leaves(node: object, path: tuple = ()) -> list[tuple]:
    """Every path to a value (dict keys, list indices), the containers included."""
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += leaves(v, (*path, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            out += leaves(v, (*path, k))
    return out


def parent(data: object, path: tuple) -> object:
    for key in path[:-1]:
        data = data[key]  # type: ignore[index]
    return data


@st.composite
def mutated_text(draw: st.DrawFn) -> str:
    data = json.loads(presets.text(draw(st.sampled_from(PRESETS))))
    duplicate_key: tuple[str, object] | None = None
    for _ in range(draw(st.integers(1, 3))):
        paths = leaves(data)
        path = draw(st.sampled_from(paths))
        where, key = parent(data, path), path[-1]
        op = draw(st.sampled_from(["number", "type", "drop", "duplicate", "edges", "key"]))
        if op == "number":
            where[key] = draw(st.sampled_from(NUMBERS))  # type: ignore[index]
        elif op == "type":
            where[key] = copy.deepcopy(draw(st.sampled_from(OTHER_TYPES)))  # type: ignore[index]
        elif op == "drop":
            del where[key]  # type: ignore[union-attr]
        elif op == "duplicate" and isinstance(where, list):
            where.insert(key, copy.deepcopy(where[key]))
        elif op == "edges":
            pair = st.lists(st.integers(-3, 40), min_size=0, max_size=3)
            field = draw(st.sampled_from(["position_edges", "velocity_edges"]))
            # A copy: a later mutation of this example must not change OTHER_TYPES itself (the
            # next examples would draw from other paths, and hypothesis calls that flaky).
            edges = draw(st.one_of(st.lists(pair, max_size=6), st.sampled_from(OTHER_TYPES)))
            data[field] = copy.deepcopy(edges)
        elif op == "key" and isinstance(data, dict) and data:
            name = draw(st.sampled_from(sorted(data)))
            duplicate_key = (name, draw(st.sampled_from(NUMBERS + OTHER_TYPES)))
    text = json.dumps(data, allow_nan=True)
    if duplicate_key is not None:  # a JSON object with the same key twice (the last one wins)
        name, value = duplicate_key
        text = text[:-1] + f", {json.dumps(name)}: {json.dumps(value)}" + "}"
    return text


def finite_result(path: Path) -> bool:
    with np.load(path, allow_pickle=False) as z:
        return all(np.isfinite(z[k]).all() for k in z.files if np.issubdtype(z[k].dtype, np.number))


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(text=mutated_text())
def test_run_on_a_mutated_preset_exits_cleanly(tmp_path_factory, capsys, text: str) -> None:
    folder = tmp_path_factory.mktemp("fuzz")
    src, out = folder / "s.json", folder / "out" / "r.npz"
    out.parent.mkdir()
    src.write_text(text)
    start = time.monotonic()
    code = main(["run", str(src), "--out", str(out), *RUN_FLAGS])
    took = time.monotonic() - start
    err = capsys.readouterr().err
    event(f"exit {code}")
    assert code in (0, 2, 3), err
    assert "Traceback" not in err and "internal error" not in err, err
    assert took < 60, f"{took:.1f} s"
    written = sorted(p.name for p in out.parent.iterdir())
    if code == 0:
        assert written == ["r.npz"] and finite_result(out)
    else:
        assert written == [], written  # no partial file, no temporary file
        assert err.startswith(("error: ", "warning: ")), err


@settings(max_examples=150, deadline=None)
@given(text=mutated_text())
def test_the_gui_validation_path_gives_a_scenario_or_a_reason(text: str) -> None:
    from formation_playground.app.session.validation import validate

    data = json.loads(text)
    try:
        scenario = validate(data)
    except ScenarioError as exc:
        assert str(exc).strip()
    else:
        assert all(math.isfinite(u.mass) for u in scenario.uavs)


VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**400), 10**400),
    st.text(max_size=20), st.booleans(), st.none(),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(value=VALUES, which=st.sampled_from(["slider", "dropdown", "vector", "checkbox"]))
def test_any_value_for_a_control_is_accepted_in_range_or_refused(value, which) -> None:
    from formation_playground.app.panels.inputs import InputRejectedError, check_update

    class Props:
        label = which
        min = {"slider": 0.1, "vector": (-20.0,) * 3}.get(which)
        max = {"slider": 10.0, "vector": (20.0,) * 3}.get(which)
        options = ("1", "2", "3") if which == "dropdown" else None

    class State:
        props = Props()
        is_button = False
        value = {"slider": 1.0, "dropdown": "1", "vector": (0.0, 3.0, 0.0), "checkbox": True}[which]

    try:
        check_update(State(), {"value": value})
    except InputRejectedError as exc:
        assert str(exc)
        return
    if which == "slider":
        assert 0.1 <= float(value) <= 10.0
    elif which == "dropdown":
        assert value in ("1", "2", "3")
    elif which == "vector":
        assert len(value) == 3 and all(-20.0 <= float(x) <= 20.0 for x in value)
    else:
        assert isinstance(value, bool)


@settings(max_examples=150, deadline=None)
@given(
    field=st.sampled_from(["alpha", "beta", "mass"]),
    value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5)),
    k=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3),
    uav=st.one_of(st.none(), st.integers(-2, 8)),
)
def test_gui_edits_then_validation_never_crash(field, value, k, uav) -> None:
    """What the panel does with a value: a draft edit, then the models (the session's path)."""
    from formation_playground import load_preset
    from formation_playground.app.session import edits
    from formation_playground.app.session.validation import validate

    draft = load_preset("paper-social").model_dump(mode="json")
    try:
        draft = edits.set_uav_field(draft, uav, field, value)
        draft = edits.set_k(draft, tuple(k))
    except ValueError as exc:
        assert str(exc)
        return
    try:
        validate(draft)
    except ScenarioError as exc:
        assert str(exc)


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("uavs", 0, "mass"), "NaN", "uavs.0.mass"),
        (("controller", "k"), [1e308, 1, 2], "k.0"),
        (("formation", "velocity"), [1e308, 0, 0], "formation.line.velocity.0"),
    ],
)
@pytest.mark.slow  # three real processes; the same property in-process is in the fast tier
def test_a_few_mutations_in_a_real_process(tmp_path, path, value, field) -> None:
    """The same property end to end, in a fresh process (the installed entry point's path)."""
    data = json.loads(presets.text("paper-social"))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    src = tmp_path / "s.json"
    src.write_text(json.dumps(data).replace('"NaN"', "NaN"))
    proc = subprocess.run(
        [sys.executable, "-m", "formation_playground", "run", str(src), "--out",
         str(tmp_path / "r.npz")], capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and field in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]
