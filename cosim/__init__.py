"""skyscale's laboratory: the paper's experiments simulated in Drake.

>>> from cosim import simulate, series_a
>>> recording = simulate(series_a(pose=(0, 90)))      # doctest: +SKIP

The names below are imported on first use, so that importing a submodule
(``cosim.cli`` for ``skyscale model``) does not import Drake.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Public name → the submodule that defines it.
_SOURCES = {
    "CosimError": "exceptions",
    "ScenarioError": "exceptions",
    "BaseOscillation": "scenario",
    "BaseTilt": "scenario",
    "Scenario": "scenario",
    "Stage": "scenario",
    "load_scenario": "scenario_file",
    "save_scenario": "scenario_file",
    "PAPER_SERIES": "scenarios",
    "paper_series": "scenarios",
    "series_a": "scenarios",
    "series_b": "scenarios",
    "series_c": "scenarios",
    "ServoModel": "servo_model",
    "ax18a": "servo_model",
    "mx28": "servo_model",
    "mx64": "servo_model",
    "mx106": "servo_model",
    "paper_servos": "servo_model",
    "xl330": "servo_model",
    "simulate": "simulation",
}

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
    "mx64",
    "mx106",
    "paper_series",
    "paper_servos",
    "save_scenario",
    "series_a",
    "series_b",
    "series_c",
    "simulate",
    "xl330",
]

if TYPE_CHECKING:
    from .exceptions import CosimError, ScenarioError
    from .scenario import BaseOscillation, BaseTilt, Scenario, Stage
    from .scenario_file import load_scenario, save_scenario
    from .scenarios import PAPER_SERIES, paper_series, series_a, series_b, series_c
    from .servo_model import (
        ServoModel,
        ax18a,
        mx28,
        mx64,
        mx106,
        paper_servos,
        xl330,
    )
    from .simulation import simulate


def __getattr__(name: str) -> object:
    module = _SOURCES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
