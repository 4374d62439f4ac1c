"""Built-in scenarios, each a JSON file in ``presets/`` that a user can copy and edit."""

from __future__ import annotations

from importlib import resources

from ...errors import ScenarioError
from ..scenario import Scenario

_PACKAGE = "formation_playground.scenario.presets"


class UnknownPresetError(ScenarioError):
    """A preset name that does not exist (bad input: the message lists the names)."""


def names() -> list[str]:
    files = resources.files(_PACKAGE).iterdir()
    return sorted(f.name.removesuffix(".json") for f in files if f.name.endswith(".json"))


def path(name: str) -> str:
    return str(resources.files(_PACKAGE) / f"{name}.json")


def text(name: str) -> str:
    if name not in names():
        raise UnknownPresetError(f"no preset {name!r}; available: {', '.join(names())}")
    return (resources.files(_PACKAGE) / f"{name}.json").read_text()


def load_preset(name: str) -> Scenario:
    """The preset ``name`` as a validated Scenario (``presets()`` lists the names)."""
    return Scenario.from_json(text(name), source=f"preset {name}")
