"""One convention for "off": ``math.inf`` turns a limit/sensor/event off, ``None`` always means
"the scenario's value", and the old string ``"none"`` is a deprecated alias of ``math.inf``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import smc_gym  # noqa: F401
from smc_gym.errors import ConfigError

HOVER = "smc_gym/QuanserHover3DOF-v0"
QTR = "smc_gym/QTRAttitude-v0"


def _run(env, n=20, seed=0):
    obs, info = env.reset(seed=seed)
    out = [obs]
    a = np.full(env.action_space.shape, 0.3) * env.action_space.high
    for _ in range(n):
        obs, r, te, tr, info = env.step(a)
        out.append(np.append(obs, [r, *info["state"], *info["control"]]))
    return np.concatenate(out)


def test_qtr_torque_limit():
    u = gym.make(QTR).unwrapped
    assert u.torque_limit == 50.0 and u.cfg["torque_limit"] == 50.0
    assert gym.make(QTR, torque_limit=None).unwrapped.torque_limit == 50.0  # the scenario's value
    off = gym.make(QTR, torque_limit=math.inf).unwrapped
    assert off.torque_limit is None and np.all(off.action_space.high == 1e4)
    with pytest.warns(DeprecationWarning, match="torque_limit"):
        old = gym.make(QTR, torque_limit="none")
    assert old.unwrapped.torque_limit is None
    assert np.array_equal(_run(old), _run(gym.make(QTR, torque_limit=math.inf)))


@pytest.mark.parametrize("name, attr", [("voltage_limit", "voltage_limit"), ("encoder_counts", "_q"),
                                        ("rate_filter_wc", "_a_rate")])
def test_hover_inf_is_off_and_none_is_default(name, attr):
    kw = {"action_mode": "voltage"} if name == "voltage_limit" else {}  # Box +-24 V, or +-1e6 V without the clip
    default = gym.make(HOVER, **kw)
    assert getattr(default.unwrapped, attr) is not None
    assert np.array_equal(_run(default), _run(gym.make(HOVER, **kw, **{name: None})))  # None: the scenario's value
    off = gym.make(HOVER, **kw, **{name: math.inf})
    assert getattr(off.unwrapped, attr) is None
    with pytest.warns(DeprecationWarning, match=name):
        old = gym.make(HOVER, **kw, **{name: "none"})
    assert getattr(old.unwrapped, attr) is None
    assert np.array_equal(_run(old), _run(off))
    assert not np.array_equal(_run(off), _run(default))


def test_hover_event_times_inf_is_never():
    env = gym.make(HOVER, scenario="hover_motor_off").unwrapped
    assert env._t_off is not None
    never = gym.make(HOVER, scenario="hover_motor_off", motor_off_time=math.inf).unwrapped
    assert never._t_off is None
    assert gym.make(HOVER, scenario="hover_motor_off", motor_off_time=None).unwrapped._t_off == env._t_off
    assert gym.make(HOVER, scenario="hover_mass_manual", mass_time=math.inf).unwrapped._t_mass is None


def test_cartpole_track_limit_inf():
    env = gym.make("smc_gym/CartPole-v0", track_limit=math.inf)
    env2 = gym.make("smc_gym/CartPole-v0")
    assert np.array_equal(_run(env), _run(env2))


@pytest.mark.parametrize("kwargs", [{"encoder_counts": -math.inf}, {"voltage_limit": math.nan},
                                    {"rate_filter_wc": "off"}])
def test_hover_bad_off_values_refused(kwargs):
    with pytest.raises(ConfigError):
        gym.make(HOVER, **kwargs)
