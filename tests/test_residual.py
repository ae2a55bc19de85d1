"""Residual wrapper: zero residual = base bitwise, scale/clipping as documented, check_env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents
import smc_gym
from smc_gym.rollout import rollout

try:
    from tests.test_env_contract import _available
except ImportError:  # pragma: no cover
    from test_env_contract import _available

RESIDUAL_IDS = [r for r, (base_id, *_) in smc_gym.RESIDUAL_ENVS.items() if _available(base_id)]


def _base_run(base_id, base, steps, **kw):
    env = gym.make(base_id, **kw)
    pol = agents.make_policy(base, env)
    return rollout(env, pol, seed=3, max_steps=steps)


@pytest.mark.parametrize("rid", RESIDUAL_IDS)
def test_zero_residual_reproduces_base_bitwise(rid):
    base_id, base, scale, period = smc_gym.RESIDUAL_ENVS[rid]
    n_agent = 30
    env = gym.make(rid)
    obs, info0 = env.reset(seed=3)
    states, controls = [info0["state"]], []
    for _ in range(n_agent):
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        states.append(info["state"])
        controls.append(info["control"])
        if term or trunc:
            break
    # the wrapper reports the info of the last control step of each agent step
    ref = _base_run(base_id, base, n_agent * period)
    np.testing.assert_array_equal(np.array(states), ref.states[::period][: len(states)])
    np.testing.assert_array_equal(np.array(controls), ref.controls[period - 1 :: period][: len(controls)])


@pytest.mark.parametrize("rid", RESIDUAL_IDS)
def test_check_env_residual_ids(rid):
    env = gym.make(rid, duration=0.1)
    check_env(env.unwrapped if not hasattr(env, "base_policy") else env, skip_render_check=True)


def test_scale_and_clipping_applied_as_documented():
    env = gym.make("smc_gym/CartPoleResidual-v0")
    env.reset(seed=0)
    w = env.unwrapped  # the innermost env
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    u_base = res._u_base.copy()
    _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_allclose(info["control"], np.clip(u_base + 5.0 * 0.5, -50, 50))
    # beyond the Box: residual clipped to [-1, 1], then the sum to the actuator limit
    u_base = res._u_base.copy()
    _, _, _, _, info = env.step(np.array([7.0], dtype=np.float32))
    np.testing.assert_allclose(info["control"], np.clip(u_base + 5.0, -50, 50))
    assert w is env.unwrapped


def test_base_controller_state_is_not_reset_or_skipped():
    """The base's integrators evolve every control step: after n steps they equal the baseline's."""
    env = gym.make("smc_gym/CartPoleResidual-v0", scenario="cartpole_paper_case2")
    env.reset(seed=0)
    for _ in range(25):
        env.step(np.zeros(1, dtype=np.float32))
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    plain = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case2")
    pol = agents.make_policy("cartpole/ftsmc_sta", plain)
    obs, _ = plain.reset(seed=0)
    for _ in range(25):
        obs, *_ = plain.step(pol.act(obs))
    pol.act(obs)  # the wrapper has already computed the next base action
    assert res.base_policy.state == pol.state


def test_residual_ids_pass_kwargs_and_base():
    env = gym.make("smc_gym/CartPoleResidual-v0", base="cartpole/gftsmc", scenario="cartpole_paper_case2", disturbance_scale=0.5)
    res = env
    while not hasattr(res, "base_policy"):
        res = res.env
    assert type(res.base_policy).__name__ == "GFTSMC"
    assert env.unwrapped.scenario.name == "cartpole_paper_case2"
    assert env.unwrapped.cfg["disturbance_scale"] == 0.5


def test_agent_period_sums_rewards():
    env = gym.make("smc_gym/CartPoleResidual-v0", agent_period=5)
    env.reset(seed=0)
    _, r, *_ , info = env.step(np.zeros(1, dtype=np.float32))
    assert info["t"] == pytest.approx(0.05)
    ref = _base_run("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", 5)
    assert r == pytest.approx(ref.rewards.sum(), rel=1e-12)


def test_bad_residual_action():
    env = gym.make("smc_gym/CartPoleResidual-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError):
        env.step(np.zeros(3, dtype=np.float32))
