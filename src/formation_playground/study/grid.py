"""The sweep grid: a validated specification, its points and the scenario of each point.

A grid has up to three axes, combined as a Cartesian product in this order:

1. gains, one of: ``scale`` (α_i and β_i multiplied together), ``alpha_beta`` (α_i = β_i = value),
   or ``alpha`` and/or ``beta`` (set separately; both given: their product);
2. ``topology``: graphs for both A and B (chain, ring, star, complete, none);
3. ``sigma_bound``: every σ bounded by the value (m/s^2), or ``"linear"`` for the unsaturated
   baseline;
4. the links (maths/links.py): ``messages`` ("state" or "position"), ``rate`` (Hz),
   ``delay`` (s), ``loss`` (Bernoulli p per packet), ``range`` (m); a point with any of them
   runs with messages and the fixed-step hybrid integrator (method rk4, the scenario's dt);
   ``hold`` and ``seed`` apply to every point.

It also may override ``duration`` and ``output_dt`` of the scenario. Example (JSON)::

    {"alpha_beta": [0.333, 1, 3], "topology": ["chain", "complete"], "sigma_bound": [1, 2]}
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Field, ValidationError, model_validator

from .. import files
from ..errors import ScenarioError, format_errors
from ..scenario.graph import TOPOLOGIES
from ..scenario.numbers import NumberFields
from ..scenario.scenario import Scenario
from . import variants

#: A grid larger than this is almost certainly a typo (use several sweeps for more).
MAX_POINTS = 100_000

Topology = Literal["chain", "ring", "star", "complete", "none"]
assert set(TOPOLOGIES) == set(Topology.__args__)  # one list of topologies, kept in step
Gain = Annotated[float, Field(ge=0, le=1e3)]
Scale = Annotated[float, Field(gt=0, le=1e3)]
SigmaBound = Literal["linear"] | Annotated[float, Field(gt=0, le=1e3)]


#: The axes, in product order; COMMUNICATION_AXES set the communication section.
COMMUNICATION_AXES = ("messages", "rate", "delay", "loss", "range")
AXES = ("scale", "alpha_beta", "alpha", "beta", "topology", "sigma_bound", *COMMUNICATION_AXES)


class GridError(ValueError):
    """A grid that cannot be swept; the message names each bad field."""


class Grid(NumberFields):
    """The axes of a sweep; every list non-empty and without repeats."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    scale: list[Scale] | None = Field(None, min_length=1, description="α_i, β_i multiplied by")
    alpha_beta: list[Gain] | None = Field(None, min_length=1, description="α_i = β_i = value")
    alpha: list[Gain] | None = Field(None, min_length=1, description="α_i = value")
    beta: list[Gain] | None = Field(None, min_length=1, description="β_i = value")
    topology: list[Topology] | None = Field(None, min_length=1, description="graph A = B")
    sigma_bound: list[SigmaBound] | None = Field(
        None, min_length=1, description="every σ bounded by value (m/s^2), or 'linear'"
    )
    messages: list[Literal["state", "position"]] | None = Field(
        None, min_length=1, description="what the UAVs broadcast"
    )
    rate: list[Annotated[float, Field(gt=0, le=1e4)]] | None = Field(
        None, min_length=1, description="broadcast rate, Hz"
    )
    delay: list[Annotated[float, Field(ge=0, le=10)]] | None = Field(
        None, min_length=1, description="link delay, s (needs a rate)"
    )
    loss: list[Annotated[float, Field(ge=0, le=1)]] | None = Field(
        None, min_length=1, description="Bernoulli loss probability per packet (needs a rate)"
    )
    range: list[Annotated[float, Field(gt=0, le=1e5)]] | None = Field(
        None, min_length=1, description="radio range, m (needs a rate)"
    )
    hold: Literal["zero_order", "taylor"] | None = Field(
        None, description="the hold of every point with a rate"
    )
    seed: int | None = Field(None, ge=0, description="the packet-loss seed of every point")
    duration: float | None = Field(None, gt=0, le=1e5, description="override, s")
    output_dt: float | None = Field(None, ge=1e-6, le=1e5, description="override, s")

    @model_validator(mode="after")
    def _check(self) -> Grid:
        for name in AXES:
            values = getattr(self, name)
            if values is not None and len(set(values)) != len(values):
                raise ValueError(f"{name}: repeated values {values}")
        gain_modes = [
            name
            for name, given in (
                ("scale", self.scale is not None),
                ("alpha_beta", self.alpha_beta is not None),
                ("alpha/beta", self.alpha is not None or self.beta is not None),
            )
            if given
        ]
        if len(gain_modes) > 1:
            raise ValueError(
                "gains: give only one of scale, alpha_beta, or alpha/beta "
                f"(got {', '.join(gain_modes)})"
            )
        if not self.axes():
            raise ValueError("the grid is empty: give at least one of " + ", ".join(AXES))
        if self.size > MAX_POINTS:
            raise ValueError(f"the grid has {self.size} points, more than {MAX_POINTS}")
        return self

    def axes(self) -> dict[str, list[Any]]:
        """The non-empty axes, in product order."""
        return {n: list(getattr(self, n)) for n in AXES if getattr(self, n) is not None}

    @property
    def size(self) -> int:
        size = 1
        for values in self.axes().values():
            size *= len(values)
        return size

    def points(self) -> list[dict[str, Any]]:
        """Every point as {axis: value}, in a fixed order (the table's order)."""
        axes = self.axes()
        return [dict(zip(axes, combo, strict=True)) for combo in itertools.product(*axes.values())]

    # ---- construction with clear errors -------------------------------------------------
    @classmethod
    def parse(cls, data: object, source: str = "grid") -> Grid:
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            raise GridError(format_errors(exc, source, "sweep grid")) from exc

    @classmethod
    def from_file(cls, path: str | Path) -> Grid:
        return cls.parse(files.read_json(path, GridError), source=str(path))


def point_scenario(base: Scenario, grid: Grid, point: dict[str, Any]) -> Scenario:
    """The scenario of one grid point; GridError (naming the point) if it is not valid."""
    edits = [variants.set_run(grid.duration, grid.output_dt)]
    if any(k in point for k in ("scale", "alpha_beta", "alpha", "beta")):
        ab = point.get("alpha_beta")
        edits.append(
            variants.set_gains(
                alpha=point.get("alpha", ab), beta=point.get("beta", ab), scale=point.get("scale")
            )
        )
    if "topology" in point:
        edits.append(variants.set_topology(point["topology"]))
    if "sigma_bound" in point:
        edits.append(variants.set_sigma(point["sigma_bound"]))
    links = {k: point[k] for k in COMMUNICATION_AXES if k in point}
    if links:
        edits.append(variants.set_communication(hold=grid.hold, seed=grid.seed, **links))
    label = ", ".join(f"{k}={v}" for k, v in point.items())
    try:
        return variants.derive(base, *edits, name=f"{base.name} [{label}]")
    except ScenarioError as exc:
        raise GridError(f"grid point {label}: {exc}") from exc
