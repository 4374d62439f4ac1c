"""What an exported scenario is called: an export must not claim to be the preset it left.

A fleet remembers the scenario it was loaded as (a preset, a file: its origin). Its settings
change live (gains, edits) without renaming it; an export of a scenario that is no longer its
origin is named ``<name>-edited`` and its description (which states the preset's gains, e.g.
"alpha = beta = 1/3") is replaced by one that says where the settings came from.
"""

from __future__ import annotations

from formation_playground import Scenario

SUFFIX = "-edited"


def edited_name(name: str) -> str:
    """``name`` marked as edited (once: a file exported edited keeps its name)."""
    return name if name.endswith(SUFFIX) else f"{name}{SUFFIX}"


def exported(scenario: Scenario, origin: Scenario) -> Scenario:
    """``scenario`` as an export names it: itself while it equals ``origin``, else renamed and
    re-described as edited from it."""
    if scenario == origin or scenario.name.endswith(SUFFIX):
        return scenario
    return scenario.model_copy(
        update={
            "name": edited_name(scenario.name),
            "description": (
                f"Edited in the playground, starting from {origin.name!r}. The fields of this "
                "file (uavs, graphs, controller) are the settings in use; the original "
                "description no longer applies."
            ),
        }
    )
