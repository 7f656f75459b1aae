"""skyscale's laboratory: the paper's experiments simulated in Drake.

>>> from cosim import simulate, series_a
>>> recording = simulate(series_a(pose=(0, 90)))      # doctest: +SKIP
"""

from .exceptions import CosimError, ScenarioError
from .scenario import BaseOscillation, BaseTilt, Scenario, Stage
from .scenario_file import load_scenario, save_scenario
from .scenarios import PAPER_SERIES, paper_series, series_a, series_b, series_c
from .servo_model import ServoModel, ax18a, mx28, paper_servos
from .simulate import simulate

__all__ = [
    "PAPER_SERIES",
    "BaseOscillation",
    "BaseTilt",
    "CosimError",
    "Scenario",
    "ScenarioError",
    "ServoModel",
    "Stage",
    "ax18a",
    "load_scenario",
    "mx28",
    "paper_series",
    "paper_servos",
    "save_scenario",
    "series_a",
    "series_b",
    "series_c",
    "simulate",
]
