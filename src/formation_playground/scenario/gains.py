"""A change of gains only (α_i, β_i, K_ω, k, σ): what a live slider does.

None of these enter the reference (6), its feasibility check or the initial state, so a change
validates only its own values, and the new Scenario and Model are made without re-validating
the scenario or re-sampling the reference: ``apply`` copies just the changed parts, and
``Simulation.set_gains`` replaces just the changed Model arrays.

What a change sets is written once, as a list of assignments (``assignments``); ``apply``
makes them on a Scenario and ``apply_to_data`` on its plain JSON data (a playground draft), so
the two cannot disagree.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, Field, model_validator

from .scenario import AttitudeGains, KOmega, Scenario, SigmaSpec, Weight, _Model

Path = tuple[str | int, ...]

#: The per-term sigma overrides a new common sigma clears (the GUI's single sigma, as in (14)).
SIGMA_OVERRIDES = ("sigma_position", "sigma_velocity", "sigma_position_edge", "sigma_velocity_edge")
UAV_SIGMA_OVERRIDES = ("sigma_position", "sigma_velocity")


class GainChange(_Model):
    """New values for some gains; a field left null is not changed."""

    uav: int | None = Field(
        None, ge=0, description="0-based UAV index for alpha/beta; null: every UAV"
    )
    alpha: Weight | None = Field(None, description="alpha_i in [0, 1e3]: weight on own position")
    beta: Weight | None = Field(None, description="beta_i in [0, 1e3]: weight on own velocity")
    K_omega: KOmega | None = Field(
        None, description="K_omega for every UAV, N m s, SPD (or diag), eigenvalues <= 1e4"
    )
    k: AttitudeGains | None = Field(
        None, description="(k1, k2, k3) for every UAV, N m, positive (<= 1e4) and distinct"
    )
    sigma: SigmaSpec | None = Field(None, description="one sigma for every term of (14)")

    @model_validator(mode="after")
    def _uav_only_for_weights(self) -> GainChange:
        if self.uav is not None and (self.K_omega, self.k, self.sigma) != (None, None, None):
            raise ValueError("uav: only alpha and beta are set per UAV here; K_omega, k and "
                             "sigma apply to every UAV")  # fmt: skip
        return self

    # ---- what it sets ----------------------------------------------------------------------
    def assignments(self, n: int) -> list[tuple[Path, Any]]:
        """(path, value) pairs on a scenario of ``n`` UAVs; a None value clears an override
        (nothing to do where there is none). Setting K_omega, k or sigma clears the per-UAV
        (and per-term) overrides, so the new value is the one every UAV uses."""
        if self.uav is not None and self.uav >= n:
            raise ValueError(f"uav: no UAV with index {self.uav} (there are {n}: 0 to {n - 1})")
        who = range(n) if self.uav is None else (self.uav,)
        out: list[tuple[Path, Any]] = []
        for name in ("alpha", "beta"):
            value = getattr(self, name)
            if value is not None:
                out += [(("uavs", i, name), value) for i in who]
        for name in ("K_omega", "k"):
            value = getattr(self, name)
            if value is not None:
                out.append((("controller", name), value))
                out += [(("uavs", i, "controller", name), None) for i in range(n)]
        if self.sigma is not None:
            out.append((("controller", "sigma"), self.sigma))
            out += [(("controller", key), None) for key in SIGMA_OVERRIDES]
            out += [
                (("uavs", i, "controller", key), None)
                for i in range(n)
                for key in UAV_SIGMA_OVERRIDES
            ]
        return out

    def model_fields_changed(self) -> set[str]:
        """The Model arrays this change replaces (the rest of the Model stays as it is)."""
        fields = {name for name in ("alpha", "beta", "K_omega", "k") if getattr(self, name)
                  is not None}  # fmt: skip
        if self.sigma is not None:
            fields |= {"sigma_p", "sigma_v", "sigma_pe", "sigma_ve"}
        return fields

    # ---- applying it ------------------------------------------------------------------------
    def apply(self, scenario: Scenario) -> Scenario:
        """The scenario with this change; the values were validated when the change was made,
        and nothing else of the scenario depends on them, so nothing is re-validated."""
        return _set_tree(scenario, _tree(self.assignments(scenario.n)))

    def apply_to_data(self, data: dict[str, Any]) -> dict[str, Any]:
        """The same change on a scenario's plain JSON data (the input is left alone)."""
        tree = _tree((path, _as_data(v)) for path, v in self.assignments(len(data["uavs"])))
        return _set_tree(data, tree)


# ---- the assignments, made on pydantic models or plain data -----------------------------------
def _tree(assignments: Iterable[tuple[Path, Any]]) -> dict:
    """Nested dict of the assignments, so that each list or model is copied once."""
    root: dict = {}
    for path, value in assignments:
        node = root
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = _Leaf(value)
    return root


@dataclass(frozen=True, slots=True)
class _Leaf:
    value: Any


def _set_tree(node: Any, tree: dict) -> Any:
    if isinstance(node, list):
        items = list(node)
        for index, sub in tree.items():
            items[index] = _assign(items[index], sub)
        return items
    if isinstance(node, dict):
        out = dict(node)
        for key, sub in tree.items():
            if key in out or (isinstance(sub, _Leaf) and sub.value is not None):
                out[key] = _assign(out.get(key), sub)
        return out
    assert isinstance(node, BaseModel)
    update = {key: _assign(getattr(node, key), sub) for key, sub in tree.items()}
    return node.model_copy(update=update)


def _assign(node: Any, sub: _Leaf | dict) -> Any:
    if isinstance(sub, _Leaf):
        return sub.value
    if node is None:  # clearing an override under a missing parent: there is nothing to clear
        return None
    return _set_tree(node, sub)


def _as_data(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if isinstance(value, tuple):
        return [_as_data(v) for v in value]
    return value
