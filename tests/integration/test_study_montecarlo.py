"""Monte Carlo: reproducible from its seed, worst cases replayable, and the linear-σ baseline
loses thrust positivity where the saturated design does not."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from formation_playground import Scenario, load_preset
from formation_playground.engine.runs import reference_at
from formation_playground.study import variants
from formation_playground.study.executors import LocalProcesses
from formation_playground.study.montecarlo import (
    TABLE_FILE,
    MonteCarloError,
    MonteCarloSpec,
    draw,
    run_montecarlo,
    sample_scenario,
)
from formation_playground.study.outcome import simulate_row

SPEC = {
    "samples": 2,
    "seed": 7,
    "position_radius": 8.0,
    "velocity_radius": 4.0,
    "baseline": True,
    "duration": 1.5,
    "output_dt": 0.1,
}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mc")
    spec = MonteCarloSpec.parse(SPEC)
    run_montecarlo(load_preset("paper-social"), spec, out, LocalProcesses(2), progress=False)
    return out


def test_draws_are_uniform_on_so3_and_within_ranges() -> None:
    spec = MonteCarloSpec.parse(SPEC)
    draws = [draw(spec, k, 5) for k in range(400)]
    r = np.concatenate([d.attitude for d in draws])
    assert np.allclose(np.swapaxes(r, 1, 2) @ r, np.eye(3), atol=1e-9)
    assert np.all(np.linalg.det(r) > 0)
    # Haar measure: the body z axis R e3 is uniform on the sphere, so its vertical component
    # is uniform on [-1, 1]: about half the UAVs start upside down (tilt > 90 degrees).
    cos_tilt = r[:, 2, 2]
    assert 0.45 < np.mean(cos_tilt < 0) < 0.55
    assert abs(np.mean(cos_tilt)) < 0.06 and abs(np.var(cos_tilt) - 1 / 3) < 0.03
    for d in draws:
        assert np.all(np.linalg.norm(d.position_offset, axis=1) <= 8.0)
        assert np.all(np.linalg.norm(d.velocity_offset, axis=1) <= 4.0)
        assert np.all((0.5 <= d.mass) & (d.mass <= 2.0))
        assert np.all((0.5 <= d.inertia) & (d.inertia <= 2.0))
    assert np.std(np.concatenate([d.mass for d in draws])) > 0.3  # heterogeneous
    assert np.array_equal(draw(spec, 3, 5).attitude, draws[3].attitude)  # seeded per sample


def test_sample_scenario_uses_the_draw() -> None:
    base = load_preset("paper-social")
    spec = MonteCarloSpec.parse(SPEC)
    s = sample_scenario(base, spec, 1, "linear")
    d = draw(spec, 1, 5)
    ref = reference_at(base.model(), 0.0)[1]
    assert np.allclose(s.uavs[2].initial.attitude, d.attitude[2])
    assert np.allclose(s.uavs[2].initial.position, ref.position[2] + d.position_offset[2])
    assert s.uavs[2].mass == d.mass[2] and s.controller.sigma.kind == "linear"


def read_table(folder: Path) -> str:
    return (folder / TABLE_FILE).read_text()


def test_reproducible_from_the_seed(first_run: Path, tmp_path: Path) -> None:
    spec = MonteCarloSpec.parse(SPEC)
    run_montecarlo(
        load_preset("paper-social"), spec, tmp_path / "same", LocalProcesses(2), progress=False
    )
    assert read_table(tmp_path / "same") == read_table(first_run)
    other = MonteCarloSpec.parse({**SPEC, "seed": 8, "samples": 1, "baseline": False})
    run_montecarlo(
        load_preset("paper-social"), other, tmp_path / "other", LocalProcesses(2), progress=False
    )
    design = [r for r in csv.DictReader(open(first_run / TABLE_FILE)) if r["variant"] == "design"]
    changed = list(csv.DictReader(open(tmp_path / "other" / TABLE_FILE)))
    assert len(changed) == 1
    assert changed[0]["max_initial_tilt_deg"] != design[0]["max_initial_tilt_deg"]
    assert changed[0]["min_thrust"] != design[0]["min_thrust"]
    # Sample k does not depend on N: the first samples of a larger run are the same draws.
    small, large = MonteCarloSpec.parse(SPEC), MonteCarloSpec.parse({**SPEC, "samples": 50})
    assert np.array_equal(draw(small, 1, 5).attitude, draw(large, 1, 5).attitude)


def test_worst_cases_are_replayable_scenarios(first_run: Path) -> None:
    files = sorted((first_run / "worst").glob("*.json"))
    assert files, "no worst cases written"
    for f in files:
        s = Scenario.from_file(f)  # the same loader as 'run FILE.json' and the playground
        assert s.n == 5 and all(u.initial is not None for u in s.uavs)
        if f.name.startswith("linear-failure"):
            assert s.controller.sigma.kind == "linear"


def test_summary_counts(first_run: Path) -> None:
    rows = list(csv.DictReader(open(first_run / TABLE_FILE)))
    assert len(rows) == 4 and {r["variant"] for r in rows} == {"design", "linear"}
    assert all(r["status"] in ("ok", "diverged") for r in rows)


def test_linear_baseline_loses_thrust_positivity_where_saturation_does_not() -> None:
    """Same start (UAV 5 far above its reference, moving up), same slope at zero: the linear σ
    demands more than g downwards, so the thrust direction leaves f_d3 > 0; the saturated σ
    keeps |u_e| within the thrust budget and the thrust positive."""
    data = load_preset("paper-nonsocial").model_dump()
    data["uavs"][4]["initial"] = {"position": [-2.0, -2.0, -6.0], "velocity": [1.0, 0.0, -2.0]}
    data["duration"], data["output_dt"] = 3.0, 0.1
    saturated = Scenario.model_validate(data)
    linear = variants.derive(saturated, variants.set_sigma("linear"))
    sat_row, lin_row = simulate_row(saturated), simulate_row(linear)
    assert sat_row["status"] == "ok" and sat_row["thrust_positive"]
    assert sat_row["min_thrust"] > 0
    assert lin_row["status"] == "diverged" and not lin_row["thrust_positive"]
    assert "f_d3" in lin_row["failure_reason"] and lin_row["failure_uav"] == 5


def test_bad_spec_names_the_field() -> None:
    with pytest.raises(MonteCarloError, match=r"mass: need 0 < min <= max"):
        MonteCarloSpec.parse({"mass": [2, 1]})
    with pytest.raises(
        MonteCarloError, match=r"samples: Input should be greater than or equal to 1"
    ):
        MonteCarloSpec.parse({"samples": 0})
