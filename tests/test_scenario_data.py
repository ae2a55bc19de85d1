"""Scenario and config data are refused with errors naming the key, before any simulation."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import CART_SCENARIO

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError
from smc_gym.scenarios import load_scenario, scenario_from_dict

GOOD = {**CART_SCENARIO, "duration": 2.0, "settings": {"disturbance_scale": 0.5}}


def test_good_dict_builds_and_runs():
    sc = scenario_from_dict(GOOD)
    env = gym.make("smc_gym/CartPole-v0", scenario=sc)
    obs, info = env.reset(seed=0)
    assert obs[0] == 0.1 and env.unwrapped.cfg["disturbance_scale"] == 0.5
    assert env.unwrapped.max_steps == 200


def test_yaml_roundtrip(tmp_path):
    import yaml

    p = tmp_path / "s.yml"
    p.write_text(yaml.safe_dump(GOOD))
    assert load_scenario(p) == scenario_from_dict(GOOD)


@pytest.mark.parametrize(
    "change,key",
    [
        ({"durration": 1.0}, "durration"),
        ({"duration": -1.0}, "duration"),
        ({"duration": float("inf")}, "duration"),
        ({"duration": "long"}, "duration"),
        ({"plant": "rocket"}, "plant"),
        ({"initial_state": {"fixed": [0.1, float("nan"), 0, 0]}}, "initial_state"),
        ({"initial_state": {"gauss": [0]}}, "gauss"),
        ({"initial_state": {"uniform": {"low": [1.0], "high": [0.0]}}}, "low"),
        ({"reference": {"type": "sine", "amplitude": [0.5]}}, "omega"),
        ({"reference": {"type": "saw", "values": [1]}}, "reference.type"),
        ({"reference": {"type": "constant", "values": [1], "extra": 2}}, "extra"),
        ({"settings": {"disturbance_scale": float("nan")}}, "disturbance_scale"),
    ],
)
def test_bad_data_refused_naming_key(change, key):
    d = {**GOOD, **change}
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(d)
    assert key in str(exc.value)


@pytest.mark.parametrize(
    "settings,key",
    [({"disturbanc_scale": 1.0}, "disturbanc_scale"), ({"disturbance_scale": "x"}, "disturbance_scale"),
     ({"disturbance_scale": -2.0}, "disturbance_scale")],
)
def test_bad_settings_refused_at_make(settings, key):
    sc = scenario_from_dict({**GOOD, "settings": settings})
    with pytest.raises(ConfigError) as exc:
        gym.make("smc_gym/CartPole-v0", scenario=sc)
    assert key in str(exc.value)


def test_wrong_dimension_initial_state_refused_before_stepping():
    sc = scenario_from_dict({**GOOD, "initial_state": {"fixed": [0.1, 0.0]}})
    with pytest.raises(ConfigError, match="initial_state"):
        gym.make("smc_gym/CartPole-v0", scenario=sc)


def test_scenario_for_another_plant_refused():
    sc = scenario_from_dict({**GOOD, "plant": "qtr"})
    with pytest.raises(ConfigError, match="plant"):
        gym.make("smc_gym/CartPole-v0", scenario=sc)
    assert np.isfinite(sc.duration)
