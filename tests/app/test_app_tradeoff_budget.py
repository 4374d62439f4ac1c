"""The playground runs scenarios through the core's run budget (scenario/budget.py): a
trade-off curve whose runs would not fit in memory gets refused points at once (never a hang or
a MemoryError), and a scenario whose message inbox would not fit is refused by the validation,
before the simulation allocates it."""

from __future__ import annotations

import threading
import time

import pytest

from formation_playground import Scenario, ScenarioError, load_preset
from formation_playground.app.session import tradeoff
from formation_playground.app.session.validation import validate


def fast_links() -> Scenario:
    """range-wander's links at 9999.9 Hz over 1e5 s: two billion message events per run."""
    data = load_preset("range-wander").model_dump(mode="json")
    data["communication"]["rate"] = 9999.9
    data.update(duration=1e5, output_dt=100.0)
    return Scenario.model_validate(data)


def test_a_point_too_large_to_run_is_a_failed_point_at_once() -> None:
    start = time.monotonic()
    point = tradeoff.run_point(fast_links())
    assert point.status == "failed" and point.social is None
    assert time.monotonic() - start < 10


def test_a_curve_of_runs_too_large_is_delivered_with_every_point_failed() -> None:
    service = tradeoff.TradeoffService(gains=(0.5, 2.0), name="tradeoff-budget-test")
    got: list[tradeoff.Curve] = []
    done = threading.Event()
    try:
        service.request_curve(fast_links(), "owner", lambda c: (got.append(c), done.set()))
        assert done.wait(180), "no curve"  # the first run may wait for the compiled maths
    finally:
        service.close()
    (curve,) = got
    assert [p.status for p in curve.points] == ["failed", "failed"]


def test_the_validation_refuses_an_inbox_that_would_not_fit() -> None:
    data = load_preset("range-wander").model_dump(mode="json")
    data["uavs"] = data["uavs"] * 100  # 500 UAVs on a chain
    data["position_edges"] = [[i, i + 1] for i in range(len(data["uavs"]) - 1)]
    data["communication"].update(rate=1e4, delay=10.0)  # 1e5 broadcasts on the air at once
    with pytest.raises(ScenarioError, match="inbox"):
        validate(data)
