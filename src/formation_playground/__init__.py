"""formation-playground: decentralised formation control of distinct quadrotors on SO(3).

Headless API::

    from formation_playground import Scenario, load_preset, simulate
    result = simulate(load_preset("paper-social"))
    result.p_e.shape  # (T, n, 3)
"""

from .closed_loop import DivergenceError
from .gains import GainChange
from .guarantee import Certificate, certify
from .metrics import Metrics
from .model import Recording
from .presets import load_preset
from .presets import names as preset_names
from .scenario import Scenario, ScenarioError
from .simulation import Result, Simulation, simulate
from .state import State

__all__ = [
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
