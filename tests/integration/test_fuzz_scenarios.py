"""Property-based (hypothesis): mutated preset files never crash ``run`` or the GUI's validation.

Each example takes a preset's JSON and mutates it: a number becomes NaN, infinite, huge, tiny,
zero or negative; a value changes type; a field is dropped; a list element or a key is
duplicated; the edge lists are broken. ``run`` (the CLI's ``main()``, in-process) must then exit
0, 2 or 3 with no traceback and no "internal error", within a bounded time, leave no partial or
temporary file, and write no NaN in a result. The same mutated data through the GUI's
validation path (``app.validation.validate``) must give a Scenario or a ScenarioError, nothing
else; and any value sent for a control is accepted within its range or refused with a reason.

The ``communication``, route (formation kind "path") and ``expect`` sections are mutated on
their own, with values of their own kinds (a loss model, a range, UAV indices, intervals):
``run`` exits cleanly, and ``check`` writes JUnit XML that parses and JSON that loads. The rows
of a results file are edited (signed or not), cut, repeated or garbled: the store trusts only
rows that pass their check and sets every other line aside, losing none.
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
    code, err = run_cleanly(tmp_path_factory, capsys, text, "")
    if code != 0:
        assert err.startswith(("error: ", "warning: ")), err


def run_cleanly(tmp_path_factory, capsys, text: str, what: str) -> tuple[int, str]:
    """``run`` on the scenario ``text``: it ends with 0, 2 or 3, never a traceback, within a
    minute, and writes a finite result or nothing (no partial or temporary file). Returns the
    exit code and stderr."""
    folder = tmp_path_factory.mktemp("fuzz")
    src, out = folder / "s.json", folder / "out" / "r.npz"
    out.parent.mkdir()
    src.write_text(text)
    start = time.monotonic()
    code = main(["run", str(src), "--out", str(out), *RUN_FLAGS])
    took = time.monotonic() - start
    err = capsys.readouterr().err
    event(f"{what}exit {code}")
    _check_clean(code, err, (0, 2, 3))
    assert took < 60, f"{took:.1f} s"
    written = sorted(p.name for p in out.parent.iterdir())
    assert written == (["r.npz"] if code == 0 else []), written
    if code == 0:
        assert finite_result(out)
    return code, err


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


# ---- the communication, path and expect sections, and the rows of a results file -------------
_INTERVALS = [{"at_most": 10}, {"at_least": 0.1}, {"at_least": 0.1, "at_most": 0.05},
              {"at_least": math.nan}, {}, {"at_most": True}, {"at_most": 1e10}, None]  # fmt: skip
_PER_UAV = [[], [{"uavs": [0, 1], "at_most": 1}], [{"uavs": [0, 9], "at_most": 1}],
            [{"uavs": [True], "at_least": 0}], [{"uavs": [], "at_most": 1}],
            [{"at_least": 0.15}], [{"uavs": [-1], "at_most": 1}]]  # fmt: skip
#: Values each field of these sections may be given, right or wrong: its own kind of value
#: (a loss model, a range, an interval, UAV indices), booleans, text, extremes.
FIELD_VALUES: dict[str, list[object]] = {
    "rate": [None, 0.5, 20.0, 200.0, 9999.9, 1e4, 1e5, 0.0, True, -1.0, math.nan, "20"],
    "delay": [0.0, 0.05, 0.5, 10.0, 11.0, True, -0.1, None],
    "loss": [None, {"kind": "bernoulli", "p": 0.3}, {"kind": "bernoulli", "p": 1.5},
             {"kind": "bernoulli", "p": True}, {"kind": "other", "p": 0.1},
             {"kind": "gilbert_elliott", "p_good_to_bad": 0.1, "p_bad_to_good": 0.5},
             {"kind": "gilbert_elliott", "p_good_to_bad": 0.1, "p_bad_to_good": 0.0}],
    "range": [None, {"radius": 5.0, "hysteresis": 0.5}, {"radius": 1e-300},
              {"radius": 3.0, "hysteresis": 3.0}, {"radius": True}, {"radius": 1e5}],
    "messages": ["state", "position", "other", True],
    "hold": ["zero_order", "taylor", None, 1],
    "seed": [0, 7, 2**63, -1, True, 1.5],
    "observer": [{"bandwidth": 30.0}, {"bandwidth": 1e3}, {"bandwidth": 0}, {"bandwidth": True}],
    "waypoints": [[[0, 0, -5], [10, 0, -5]], [[0, 0, -5], [0, 0, -5], [1, 0, -5]],
                  [[0, 0, -5], [10, 0, -5], [10, 0, -25]], [[1e308, 0, 0], [0, 0, 0]],
                  [[0, 0, -5]], [[0, 0, -5], [10, True, -5], [20, 5, -5]],
                  [[0, 0, -5], [1e-6, 0, -5], [1e5, 0, -5]]],
    "times": [None, [0, 1, 2, 3], [0, 1e-300, 1, 2], [0, 5, 10, 15, 20, 25, 30, 35, 40],
              [True, 1, 2, 3], [0, 2, 2, 3], [0, 1e6], [1, 2, 3, 4]],
    "speed": [None, 0.05, 0.01, 1e-300, 4.0, 1e3, True, 0, -1.0],
    "closed": [True, False, 1, "yes", None],
    "kind": ["path", "line", "circle", "loop", True],
    "breathing": [{"amplitude": 0.5, "period": 2.0}, {"amplitude": 1.0}, {"period": True}],
    "diverges": [True, False, 1, "yes"],
    "formation_time": _INTERVALS, "tracking_time": _INTERVALS, "social": _INTERVALS,
    "max_error": _PER_UAV, "final_error": _PER_UAV, "departure": _PER_UAV,
    "min_thrust": _PER_UAV, "thrust_above_epsilon": [True, False, 0, None],
}  # fmt: skip
#: Fields each section may be given, besides those it has.
SECTION_FIELDS = {
    "communication": ["rate", "delay", "loss", "range", "messages", "hold", "seed", "observer"],
    "formation": ["waypoints", "times", "speed", "closed", "kind", "breathing"],
    "expect": ["diverges", "formation_time", "tracking_time", "social", "max_error",
               "final_error", "departure", "min_thrust", "thrust_above_epsilon"],
}  # fmt: skip
#: An open route, flown by the formation test instead of figure-eight's closed one at times.
OPEN_ROUTE = {"kind": "path", "speed": 3.0,
              "waypoints": [[0, 0, -5], [12, 2, -5], [22, 12, -7], [30, 12, -6]]}  # fmt: skip


def section_base(section: str, open_route: bool) -> dict:
    """A scenario with the section: range-wander's links; figure-eight's closed route, or an
    open one; the paper's claims (examples/paper-social.json)."""
    if section == "communication":
        return json.loads(presets.text("range-wander"))
    if section == "formation":
        data = json.loads(presets.text("figure-eight"))
        if open_route:
            data.update(formation=copy.deepcopy(OPEN_ROUTE), duration=8.0)
        return data
    from support import EXAMPLES

    return json.loads((EXAMPLES / "paper-social.json").read_text())


@st.composite
def mutated_section(draw: st.DrawFn, section: str) -> str:
    """A scenario whose ``section`` (and only it) is mutated: a field given a value of its own
    kind or not, dropped or added; a number deep inside it replaced; or the section emptied
    (an empty expect section: nothing to check)."""
    data = section_base(section, draw(st.booleans()))
    node = data[section]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["value", "value", "add", "drop", "number", "empty"]))
        if op == "empty":
            node.clear()
            continue
        fields = sorted(node)
        if op == "add" or not fields:
            name = draw(st.sampled_from(SECTION_FIELDS[section]))
            node[name] = copy.deepcopy(draw(st.sampled_from(FIELD_VALUES[name])))
        elif op == "drop" and len(fields) > 1:  # the formation keeps its kind: it has one
            del node[draw(st.sampled_from([f for f in fields if f != "kind"]))]
        elif op == "value":
            name = draw(st.sampled_from(fields))
            node[name] = copy.deepcopy(draw(st.sampled_from(FIELD_VALUES.get(name, NUMBERS))))
        else:
            deep = [p for p in leaves(data) if p[0] == section and len(p) > 2]
            if deep:
                path = draw(st.sampled_from(deep))
                parent(data, path)[path[-1]] = draw(st.sampled_from([*NUMBERS, True]))  # type: ignore[index]
    return json.dumps(data, allow_nan=True)


def _check_clean(code: int, err: str, codes: tuple[int, ...]) -> None:
    assert code in codes, err
    assert "Traceback" not in err and "internal error" not in err, err


@settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(section=st.sampled_from(["communication", "formation"]), data=st.data())
def test_run_on_a_mutated_communication_or_route_exits_cleanly(
    tmp_path_factory, capsys, section, data
) -> None:
    run_cleanly(tmp_path_factory, capsys, data.draw(mutated_section(section)), f"{section}: ")


@settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(text=mutated_section("expect"))
def test_check_on_a_mutated_expect_section_writes_valid_reports(
    tmp_path_factory, capsys, text: str
) -> None:
    import xml.etree.ElementTree as ET

    folder = tmp_path_factory.mktemp("fuzz")
    src, junit, report = folder / "s.json", folder / "junit.xml", folder / "report.json"
    data = json.loads(text)
    data["duration"] = 2.0  # the claims are checked against a short run: quick
    src.write_text(json.dumps(data, allow_nan=True))
    code = main(["check", str(src), "--quiet", "--junit", str(junit), "--json", str(report)])
    err = capsys.readouterr().err
    event(f"expect: exit {code}")
    _check_clean(code, err, (0, 2, 3, 4))
    (suite,) = ET.fromstring(junit.read_bytes())  # well-formed, one suite
    assert int(suite.get("tests")) >= 1
    (entry,) = json.loads(report.read_text())["files"]
    assert entry["exit_code"] == code


@pytest.fixture(scope="module")
def store_lines(tmp_path_factory) -> list[bytes]:
    """The results file of a small sweep (three points: an ok row, and whatever the others
    are), as it was written."""
    from formation_playground import load_preset
    from formation_playground.study.executors import InProcess
    from formation_playground.study.grid import Grid
    from formation_playground.study.sweep import RESULTS_FILE, run_sweep

    out = tmp_path_factory.mktemp("store")
    grid = Grid.parse({"sigma_bound": [1, "linear"], "duration": 1, "output_dt": 0.1})
    run_sweep(load_preset("paper-social"), grid, out, InProcess(), progress=False)
    return (out / RESULTS_FILE).read_bytes().splitlines(keepends=True)


ROW_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**30), 10**30),
    st.text(max_size=8), st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
    st.sampled_from(["ok", "diverged", "timeout", "failed"]),
)  # fmt: skip


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_a_mutated_results_file_gives_trusted_rows_or_rejections(
    tmp_path_factory, store_lines, data
) -> None:
    """Rows edited (a field set to any value, dropped or added; then signed or not), lines
    cut, repeated or garbled: the store trusts only rows that pass the check, sets every other
    line aside, and nothing is lost."""
    from formation_playground.study.outcome import check_row
    from formation_playground.study.store import ResultStore, checksum, csv_text

    lines = list(store_lines)
    for _ in range(data.draw(st.integers(1, 4))):
        k = data.draw(st.integers(0, len(lines) - 1))
        op = data.draw(st.sampled_from(["field", "drop", "add", "cut", "repeat", "garble"]))
        if op in ("field", "drop", "add"):
            try:
                entry = json.loads(lines[k])
                row = entry["row"]
                names = sorted(row)
            except (ValueError, KeyError, TypeError):
                continue
            name = data.draw(st.sampled_from(names)) if op != "add" else "extra"
            if op == "drop":
                row.pop(name)
            else:
                row[name] = data.draw(ROW_VALUES)
            if data.draw(st.booleans()):  # signed, as an edit made knowingly would be
                entry["sha256"] = checksum(entry["key"], entry["scenario"], row)
            lines[k] = (json.dumps(entry, allow_nan=True) + "\n").encode()
        elif op == "cut":
            lines[k] = lines[k][: data.draw(st.integers(0, len(lines[k]) - 1))] + b"\n"
        elif op == "repeat":
            lines.insert(k, lines[k])
        else:
            at = data.draw(st.integers(0, len(lines[k]) - 1))
            lines[k] = lines[k][:at] + data.draw(st.binary(min_size=1, max_size=3)) + lines[k][at:]
    folder = tmp_path_factory.mktemp("fuzz-store")
    path = folder / "points.jsonl"
    path.write_bytes(b"".join(lines))
    store = ResultStore(path, check_row, warn=lambda text: None)
    for row in store.rows.values():
        check_row(row)  # every trusted row passes the check
    columns = sorted({name for row in store.rows.values() for name in row})
    assert "nan" not in csv_text(store.rows.values(), columns).lower()
    aside = path.with_name("points.jsonl.rejected")
    kept_and_aside = file_lines(path.read_bytes()) + (
        file_lines(aside.read_bytes()) if aside.exists() else []
    )
    assert sorted(kept_and_aside) == sorted(file_lines(b"".join(lines)))  # nothing is lost


def file_lines(data: bytes) -> list[bytes]:
    """The lines of a file as the store reads them (split at newlines only), each ending in
    one (the rejected file completes a line cut short)."""
    parts = data.split(b"\n")
    return [part + b"\n" for part in parts[:-1]] + ([parts[-1] + b"\n"] if parts[-1] else [])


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
