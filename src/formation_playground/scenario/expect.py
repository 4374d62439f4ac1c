"""What a run must satisfy: the optional ``expect`` section of a scenario file.

A scenario states its claims next to its settings, for example the paper's (section 7): the
non-social UAVs 1-4 stay within 0.1 m of their references, the social ones leave them by more
than 0.15 m, and every UAV keeps f_i >= eps_i (Proposition 15)::

    "expect": {
      "max_error": [{"uavs": [0, 1, 2, 3], "at_most": 0.1}],
      "thrust_above_epsilon": true,
      "formation_time": {"at_most": 20}
    }

Each bound is an interval with either end optional. Per-UAV bounds take 0-based UAV indices,
as the edge lists do (``uavs`` left out: every UAV); reports name them "UAV k", 1-based.
``diverges: true`` turns the claim around: the run must be stopped as diverging (a
demonstration of what a linear sigma does), and nothing else can be expected of it.

:func:`evaluate` compares an :class:`Expectations` with a run's metrics; it is what the
``check`` command, :func:`formation_playground.testing.assert_meets` and the playground's
scenario download use. The metrics themselves are defined once, in ``metrics.py``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Annotated

from pydantic import ConfigDict, Field, model_validator

from ..results.metrics import Metrics
from .numbers import NumberFields

#: Bounds beyond this are not a claim about a quadrotor run (m, s, N alike).
MAX_BOUND = 1e9
_Bound = Annotated[float, Field(ge=-MAX_BOUND, le=MAX_BOUND)]


class _Model(NumberFields):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Interval(_Model):
    """A closed interval [at_least, at_most]; either end may be left out, not both."""

    at_least: _Bound | None = Field(None, description="lower bound (inclusive), in the unit")
    at_most: _Bound | None = Field(None, description="upper bound (inclusive), in the unit")

    @model_validator(mode="after")
    def _check(self) -> Interval:
        if self.at_least is None and self.at_most is None:
            raise ValueError("give at_least, at_most or both")
        if self.at_least is not None and self.at_most is not None:
            if self.at_least > self.at_most:
                raise ValueError(f"at_least = {self.at_least} is above at_most = {self.at_most}")
        return self

    def contains(self, value: float) -> bool:
        return (self.at_least is None or value >= self.at_least) and (
            self.at_most is None or value <= self.at_most
        )

    def text(self, unit: str) -> str:
        if self.at_most is None:
            return f">= {self.at_least:g} {unit}"
        if self.at_least is None:
            return f"<= {self.at_most:g} {unit}"
        return f"in [{self.at_least:g}, {self.at_most:g}] {unit}"


class PerUav(Interval):
    """An interval that every selected UAV's value must lie in."""

    uavs: list[Annotated[int, Field(ge=0)]] | None = Field(
        None,
        min_length=1,
        description="0-based UAV indices, as in the edge lists; left out: every UAV",
    )


class Expectations(_Model):
    """What the run must satisfy; every part is optional."""

    diverges: bool = Field(
        False,
        description="true: the run must be stopped as diverging (nothing else may be expected)",
    )
    formation_time: Interval | None = Field(
        None, description="s; the run must form (a run that never forms fails any bound)"
    )
    tracking_time: Interval | None = Field(
        None, description="s; the run must track (a run that never tracks fails any bound)"
    )
    social: Interval | None = Field(None, description="m; the mean departure (metrics.social)")
    max_error: list[PerUav] = Field(
        default_factory=list, description="m; max over time of |p_e,i|, per selected UAV"
    )
    final_error: list[PerUav] = Field(
        default_factory=list, description="m; |p_e,i| at the end, per selected UAV"
    )
    departure: list[PerUav] = Field(
        default_factory=list, description="m; metrics.departure, per selected UAV"
    )
    min_thrust: list[PerUav] = Field(
        default_factory=list, description="N; min over time of f_i, per selected UAV"
    )
    thrust_above_epsilon: bool = Field(
        False, description="true: every UAV keeps f_i >= eps_i, its Proposition 15 floor"
    )

    @model_validator(mode="after")
    def _check(self) -> Expectations:
        if self.diverges and self.claims():
            raise ValueError(
                "diverges = true: a diverging run has no metrics; remove "
                + ", ".join(self.claims())
            )
        return self

    def claims(self) -> list[str]:
        """The names of the parts that are set, besides ``diverges``."""
        return [
            name
            for name in type(self).model_fields
            if name != "diverges" and getattr(self, name) not in (None, False, [])
        ]

    def check_indices(self, n: int) -> None:
        """Raise ValueError, naming the field, for a UAV index that a fleet of ``n`` lacks."""
        for name in ("max_error", "final_error", "departure", "min_thrust"):
            for k, bound in enumerate(getattr(self, name)):
                for index in bound.uavs or []:
                    if index >= n:
                        raise ValueError(
                            f"expect.{name}[{k}].uavs: index {index} does not exist (indices "
                            f"are 0-based, there are {n} UAVs: 0 to {n - 1})"
                        )


@dataclass(frozen=True)
class Check:
    """One expectation against what the run measured."""

    name: str  # what is checked, e.g. "max |p_e|, UAVs 1-4"
    expected: str  # e.g. "<= 0.1 m"
    measured: str  # e.g. "0.0013 m (UAV 4)"
    passed: bool

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def uav_list(indices: list[int] | None, n: int) -> str:
    """'every UAV', 'UAV 3' or 'UAVs 1-4' / 'UAVs 1, 3, 5' (1-based, as every table)."""
    if indices is None:
        return "every UAV"
    labels = sorted({i + 1 for i in indices})
    if len(labels) == 1:
        return f"UAV {labels[0]}"
    if labels == list(range(labels[0], labels[-1] + 1)):
        return f"UAVs {labels[0]}-{labels[-1]}"
    return "UAVs " + ", ".join(str(k) for k in labels)


def _time_check(name: str, bound: Interval, measured: float | None) -> Check:
    if measured is None:
        return Check(name, bound.text("s"), "never", False)
    return Check(name, bound.text("s"), f"{measured:.3f} s", bound.contains(measured))


def _per_uav_check(name: str, unit: str, bound: PerUav, values: list[float]) -> Check:
    """Every selected UAV inside the interval; the measured text shows the deciding values."""
    selected = bound.uavs if bound.uavs is not None else list(range(len(values)))
    lowest = min(selected, key=lambda i: values[i])
    highest = max(selected, key=lambda i: values[i])
    parts = []
    if bound.at_least is not None:
        parts.append(f"min {values[lowest]:.4g} {unit} (UAV {lowest + 1})")
    if bound.at_most is not None:
        parts.append(f"max {values[highest]:.4g} {unit} (UAV {highest + 1})")
    passed = all(bound.contains(values[i]) for i in selected)
    label = f"{name}, {uav_list(bound.uavs, len(values))}"
    return Check(label, bound.text(unit), ", ".join(parts), passed)


def evaluate(expect: Expectations, metrics: Metrics) -> list[Check]:
    """The checks of a run that ran to the end (an expected divergence that did not come
    fails)."""
    checks: list[Check] = []
    if expect.diverges:
        return [Check("outcome", "diverges", "ran to the end", False)]
    if expect.formation_time is not None:
        checks.append(_time_check("formation time", expect.formation_time, metrics.formation_time))
    if expect.tracking_time is not None:
        checks.append(_time_check("tracking time", expect.tracking_time, metrics.tracking_time))
    if expect.social is not None:
        value, bound = metrics.social, expect.social
        checks.append(
            Check("social measure", bound.text("m"), f"{value:.4g} m", bound.contains(value))
        )
    for name, label, unit in (
        ("max_error", "max |p_e|", "m"),
        ("final_error", "final |p_e|", "m"),
        ("departure", "departure", "m"),
        ("min_thrust", "min f", "N"),
    ):
        values = getattr(metrics, name)
        checks += [_per_uav_check(label, unit, bound, values) for bound in getattr(expect, name)]
    if expect.thrust_above_epsilon:
        below = [i for i, ok in enumerate(metrics.thrust_above_epsilon) if not ok]
        margin = [f - e for f, e in zip(metrics.min_thrust, metrics.epsilon, strict=True)]
        worst = min(range(len(margin)), key=lambda i: margin[i])
        measured = f"min f - eps = {margin[worst]:.4g} N (UAV {worst + 1})"
        checks.append(Check("f_i >= eps_i, every UAV", "holds", measured, not below))
    return checks


def evaluate_divergence(expect: Expectations, reason: str) -> list[Check]:
    """The checks of a run that was stopped as diverging (``reason`` says where and why)."""
    return [Check("outcome", "diverges" if expect.diverges else "runs to the end", reason,
                  expect.diverges)]  # fmt: skip


def from_metrics(metrics: Metrics, margin: float = 0.2) -> Expectations:
    """A starting ``expect`` for a run found good: today's values with a relative margin.

    Times and errors may grow by ``margin`` (errors by at least 1 mm), the social measure may
    move by ``margin`` either way, and the thrust floor must keep holding where it held. The
    playground's *Download scenario* uses it to turn a live setting into a regression check.
    """
    grow = 1.0 + margin

    def upper(value: float, floor: float = 0.0) -> float:
        return float(f"{max(value * grow, value + floor):.3g}")

    out: dict[str, object] = {}
    if metrics.formation_time is not None:
        out["formation_time"] = {"at_most": upper(metrics.formation_time, 0.1)}
    if metrics.tracking_time is not None:
        out["tracking_time"] = {"at_most": upper(metrics.tracking_time, 0.1)}
    social = metrics.social
    out["social"] = {
        "at_least": float(f"{social * (1 - margin):.3g}"),
        "at_most": upper(social, 1e-3),
    }
    out["max_error"] = [{"at_most": upper(max(metrics.max_error), 1e-3)}]
    if all(metrics.thrust_above_epsilon):
        out["thrust_above_epsilon"] = True
    return Expectations.model_validate(out)
