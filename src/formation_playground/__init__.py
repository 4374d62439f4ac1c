"""formation-playground: decentralised formation control of distinct quadrotors on SO(3).

Headless API::

    from formation_playground import Scenario, load_preset, simulate
    result = simulate(load_preset("paper-social"))
    result.p_e.shape  # (T, n, 3)

The names below are loaded when first used: importing a submodule (the CLI, one command)
does not import numba and the compiled maths, so ``formation-playground --help`` starts at
once and Ctrl-C in its first second is the CLI's to handle.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Each public name and the module that defines it.
_WHERE = {
    "DROPPED": "engine.runs",
    "LIVE": "engine.runs",
    "STALE": "engine.runs",
    "State": "engine.state",
    "DivergenceError": "errors",
    "ScenarioError": "errors",
    "Recording": "maths.model",
    "Metrics": "results.metrics",
    "Result": "results.result",
    "GainChange": "scenario.gains",
    "Certificate": "scenario.guarantee",
    "certify": "scenario.guarantee",
    "load_preset": "scenario.presets",
    "preset_names": "scenario.presets",
    "Scenario": "scenario.scenario",
    "Simulation": "simulation",
    "simulate": "simulation",
}
__all__ = [
    "DROPPED",
    "LIVE",
    "STALE",
    "Certificate",
    "DivergenceError",
    "GainChange",
    "Metrics",
    "Recording",
    "Result",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "State",
    "certify",
    "load_preset",
    "preset_names",
    "simulate",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'formation_playground' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), _ORIGINAL.get(name, name))
    globals()[name] = value  # found once: later lookups do not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


#: A public name that its module spells otherwise.
_ORIGINAL = {"preset_names": "names"}

if TYPE_CHECKING:
    from .engine.runs import DROPPED, LIVE, STALE
    from .engine.state import State
    from .errors import DivergenceError, ScenarioError
    from .maths.model import Recording
    from .results.metrics import Metrics
    from .results.result import Result
    from .scenario.gains import GainChange
    from .scenario.guarantee import Certificate, certify
    from .scenario.presets import load_preset
    from .scenario.presets import names as preset_names
    from .scenario.scenario import Scenario
    from .simulation import Simulation, simulate
