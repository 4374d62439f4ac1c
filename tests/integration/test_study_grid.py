"""The sweep grid: validation with errors that name the field, points and their scenarios."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from formation_playground import load_preset
from formation_playground.study.grid import Grid, GridError, point_scenario
from formation_playground.study.store import ResultStore, task_key


@pytest.mark.parametrize(
    ("spec", "field", "words"),
    [
        ({"alpha": [1, -1]}, "alpha.1", "greater than or equal to 0"),
        ({"scale": [0]}, "scale.0", "greater than 0"),
        ({"topology": ["tree"]}, "topology.0", "'chain'"),
        ({"sigma_bound": ["lin"]}, "sigma_bound.0", "'linear'"),
        ({"alpha_beta": []}, "alpha_beta", "at least 1"),
        ({"alpha_beta": [1, 1]}, "(top level)", "alpha_beta: repeated values"),
        ({"scale": [1], "alpha": [2]}, "(top level)", "only one of scale, alpha_beta"),
        ({}, "(top level)", "the grid is empty"),
        ({"alpha": [1], "gamma": [2]}, "gamma", "Extra inputs are not permitted"),
        ({"alpha": "x"}, "alpha", "valid list"),
    ],
)
def test_bad_grid_names_the_field(spec: dict[str, object], field: str, words: str) -> None:
    with pytest.raises(GridError) as info:
        Grid.parse(spec)
    message = str(info.value)
    assert message.startswith("grid: invalid sweep grid")
    line = next(ln for ln in message.splitlines()[1:] if ln.strip().startswith(field + ":"))
    assert words in line, message


def test_grid_file_errors(tmp_path: Path) -> None:
    bad = tmp_path / "grid.json"
    bad.write_text("{not json")
    with pytest.raises(GridError, match="not valid JSON"):
        Grid.from_file(bad)
    bad.write_text(json.dumps({"topology": ["ring", "mesh"]}))
    with pytest.raises(GridError, match=r"topology\.1"):
        Grid.from_file(bad)


def test_points_are_the_product_in_order() -> None:
    grid = Grid.parse({"alpha_beta": ["0.5", 2], "topology": ["chain", "ring"], "sigma_bound": [1]})
    assert grid.size == 4
    assert grid.points() == [
        {"alpha_beta": 0.5, "topology": "chain", "sigma_bound": 1.0},
        {"alpha_beta": 0.5, "topology": "ring", "sigma_bound": 1.0},
        {"alpha_beta": 2.0, "topology": "chain", "sigma_bound": 1.0},
        {"alpha_beta": 2.0, "topology": "ring", "sigma_bound": 1.0},
    ]


def test_point_scenario_applies_every_axis() -> None:
    base = load_preset("paper-nonsocial")  # alpha = beta = 3, chain, sigma bounded by 1
    grid = Grid.parse(
        {"scale": [0.5], "topology": ["ring"], "sigma_bound": ["linear"], "duration": 2}
    )
    s = point_scenario(base, grid, grid.points()[0])
    assert {u.alpha for u in s.uavs} == {1.5} and {u.beta for u in s.uavs} == {1.5}
    assert sorted(tuple(sorted(e)) for e in s.position_edges) == [
        (0, 1),
        (0, 4),
        (1, 2),
        (2, 3),
        (3, 4),
    ]
    assert s.controller.sigma.kind == "linear" and s.controller.sigma.k0 == 1.0
    assert s.duration == 2
    grid = Grid.parse({"alpha": [0.1], "beta": [5], "sigma_bound": [2.5]})
    s = point_scenario(base, grid, grid.points()[0])
    assert {u.alpha for u in s.uavs} == {0.1} and {u.beta for u in s.uavs} == {5.0}
    assert s.controller.sigma.kind == "bounded" and s.controller.sigma.kinf == 2.5


def test_store_ignores_a_line_cut_short(tmp_path: Path) -> None:
    path = tmp_path / "points.jsonl"
    store = ResultStore(path)
    store.append("a", {"x": 1})
    with path.open("a") as fh:
        fh.write('{"key": "b", "row": {"x"')  # the write an interruption cut short
    again = ResultStore(path)
    assert again.rows == {"a": {"x": 1}}
    again.append("c", {"x": 3})
    assert ResultStore(path).rows == {"a": {"x": 1}, "c": {"x": 3}}
    assert task_key({"a": 1, "b": [1.5]}) == task_key({"b": [1.5], "a": 1})
    assert task_key({"a": 1}) != task_key({"a": 2})
