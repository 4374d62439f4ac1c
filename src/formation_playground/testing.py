"""A helper for users' own test suites: check a run against what it should do, in one line.

::

    from formation_playground import load_preset, simulate
    from formation_playground.testing import assert_meets

    def test_my_gains_keep_the_paper_claims():
        result = simulate(my_scenario)
        assert_meets(result, {"max_error": [{"uavs": [0, 1, 2, 3], "at_most": 0.1}],
                              "thrust_above_epsilon": True})

The expectations are those of a scenario file's ``expect`` section (``expect.py``); left out,
the scenario's own section is used.
"""

from __future__ import annotations

from collections.abc import Mapping

from .results.result import Result
from .scenario.expect import Check, Expectations, evaluate


def failures(result: Result, expect: Expectations | Mapping | None = None) -> list[Check]:
    """The checks of ``result`` that fail (empty: it meets every expectation)."""
    if expect is None:
        expect = result.scenario.expect
        if expect is None:
            raise ValueError(
                f"scenario {result.scenario.name!r} has no expect section: pass the expectations"
            )
    if not isinstance(expect, Expectations):
        expect = Expectations.model_validate(dict(expect))
    expect.check_indices(result.scenario.n)
    return [c for c in evaluate(expect, result.metrics) if not c.passed]


def assert_meets(result: Result, expect: Expectations | Mapping | None = None) -> None:
    """Raise AssertionError listing every expectation that ``result`` fails."""
    failed = failures(result, expect)
    if failed:
        lines = [f"  {c.name}: expected {c.expected}, measured {c.measured}" for c in failed]
        raise AssertionError(
            f"{result.scenario.name}: {len(failed)} expectation(s) failed\n" + "\n".join(lines)
        )
