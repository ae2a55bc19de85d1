"""Named scenarios as data, one module per plant (``smc_gym.scenarios.<plant>``).

``get_scenario(name, plant)`` imports the plant's module lazily, so adding a plant never
edits this file. A plant module fills ``SCENARIOS: dict[str, Scenario]`` and names its
``DEFAULT``.
"""

from __future__ import annotations

import importlib

from smc_gym.errors import ConfigError, UnknownScenarioError
from smc_gym.scenarios.base import (
    ConstantReference,
    FixedState,
    RandomSteps,
    Reference,
    Scenario,
    SineReference,
    StepSequence,
    UniformState,
    set_index,
    stack,
)
from smc_gym.scenarios.io import load_scenario, scenario_from_dict

__all__ = [
    "ConstantReference", "FixedState", "RandomSteps", "Reference", "Scenario", "SineReference",
    "StepSequence", "UniformState", "get_scenario", "list_scenarios", "resolve_scenario",
    "set_index", "stack", "scenario_from_dict", "load_scenario",
]


def _module(plant: str):
    return importlib.import_module(f"smc_gym.scenarios.{plant}")


def list_scenarios(plant: str) -> list[str]:
    """Names of the scenarios of one plant, in registration order."""
    return list(_module(plant).SCENARIOS)


def get_scenario(name: str, plant: str) -> Scenario:
    table = _module(plant).SCENARIOS
    if name not in table:
        raise UnknownScenarioError(
            f"unknown scenario {name!r} for plant {plant!r}; valid scenarios: {list(table)}"
        )
    return table[name]


def resolve_scenario(scenario, plant: str) -> Scenario:
    """A name, a Scenario object, or None (the plant's default) -> a Scenario of that plant."""
    if scenario is None:
        return get_scenario(_module(plant).DEFAULT, plant)
    if isinstance(scenario, str):
        return get_scenario(scenario, plant)
    if isinstance(scenario, Scenario):
        if scenario.plant != plant:
            raise ConfigError(f"scenario {scenario.name!r} is for plant {scenario.plant!r}, not {plant!r}")
        return scenario
    raise ConfigError(f"scenario must be a name (str) or a Scenario, got {type(scenario).__name__}")
