"""Typed settings: one frozen dataclass per env, the schema read from its fields, followed from
``gym.make`` to ``env.cfg.<name>`` (smc_gym/envs/settings.py)."""

from __future__ import annotations

import dataclasses
import math
import pickle

import gymnasium as gym
import pytest

import smc_gym  # noqa: F401 - registers the ids
from smc_gym.config import Param, Settings
from smc_gym.envs.cartpole import CartPoleEnv
from smc_gym.envs.hover import QuanserHoverEnv
from smc_gym.envs.qtr import QTRAttitudeEnv
from smc_gym.envs.settings import CartPoleSettings, HoverSettings, QTRSettings, USVSettings
from smc_gym.envs.usv_formation import USVFormationParallelEnv
from smc_gym.errors import ConfigError

PAIRS = [(QTRAttitudeEnv, QTRSettings), (QuanserHoverEnv, HoverSettings), (CartPoleEnv, CartPoleSettings),
         (USVFormationParallelEnv, USVSettings)]


@pytest.mark.parametrize("env_cls,settings_cls", PAIRS, ids=lambda c: c.__name__)
def test_each_env_reads_its_schema_from_its_settings_dataclass(env_cls, settings_cls):
    assert env_cls.settings_type is settings_cls
    assert env_cls.schema == settings_cls.schema()
    for f in dataclasses.fields(settings_cls):
        p = f.metadata["param"]
        assert isinstance(p, Param) and p.default == f.default and p.doc  # every field documented


def test_cfg_is_the_frozen_typed_instance_built_from_make_kwargs():
    env = gym.make("smc_gym/QTRAttitude-v0", torque_limit=20, disturbance_scale=None)
    cfg = env.unwrapped.cfg
    assert type(cfg) is QTRSettings and isinstance(cfg, Settings)
    assert cfg.torque_limit == 20.0 and type(cfg.torque_limit) is float  # validated and converted
    assert cfg.disturbance_scale == 1.0  # None: not given -> the scenario's value / the default
    assert cfg["torque_limit"] == cfg.torque_limit and "variant" in cfg and "nope" not in cfg
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.torque_limit = 1.0  # type: ignore[misc]
    with pytest.raises(KeyError):
        cfg["nope"]
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert gym.make("smc_gym/QTRAttitude-v0", torque_limit=math.inf).unwrapped.cfg.torque_limit == math.inf


def test_an_unknown_or_bad_setting_is_refused_before_anything_runs():
    with pytest.raises(TypeError, match="torque_limt"):  # an unknown keyword, as Python calls have it
        gym.make("smc_gym/QTRAttitude-v0", torque_limt=20)
    with pytest.raises(ConfigError, match="encoder_counts"):
        gym.make("smc_gym/QuanserHover3DOF-v0", encoder_counts=0.5)
