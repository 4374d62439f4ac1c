"""What an edited scenario is called: an export must not claim to be the preset it left.

Every edit made in the playground renames the draft ``<name>-edited`` and replaces the
preset's description (which states the preset's gains, e.g. "alpha = beta = 1/3") by one that
says where the settings came from. Pure functions of the plain draft dict.
"""

from __future__ import annotations

import copy

from formation_playground import Scenario

from .edits import Draft

SUFFIX = "-edited"


def edited_name(name: str) -> str:
    return name if name.endswith(SUFFIX) else f"{name}{SUFFIX}"


def mark_edited(draft: Draft) -> Draft:
    """The draft renamed and re-described as edited (idempotent; the input is left alone)."""
    name = str(draft.get("name") or "scenario")
    if name.endswith(SUFFIX):
        return draft
    return {**copy.deepcopy(draft), **edited_fields(name)}


def mark_scenario_edited(scenario: Scenario) -> Scenario:
    """The same for a Scenario (a gain change made straight on the running one)."""
    if scenario.name.endswith(SUFFIX):
        return scenario
    return scenario.model_copy(update=edited_fields(scenario.name))


def edited_fields(name: str) -> dict[str, str]:
    return {
        "name": edited_name(name),
        "description": (
            f"Edited in the playground, starting from {name!r}. The fields of this file (uavs, "
            "graphs, controller) are the settings in use; the original description no longer "
            "applies."
        ),
    }
