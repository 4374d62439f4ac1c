"""formation-playground: decentralised formation control of distinct quadrotors on SO(3).

Headless API::

    from formation_playground import Scenario, load_preset, simulate
    result = simulate(load_preset("paper-social"))
    result.p_e.shape  # (T, n, 3)
"""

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
