"""Registry and SB3 adapter: names, errors, one evaluation path for scripted and learned policies."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import agents
import smc_gym  # noqa: F401
from smc_gym.errors import UnknownPolicyError


def test_list_contains_cartpole_baselines():
    names = agents.list_policies("cartpole")
    assert {"cartpole/tsmc", "cartpole/gftsmc", "cartpole/ftsmc_sta"} <= set(names)


def test_unknown_policy_lists_registered():
    env = gym.make("smc_gym/CartPole-v0")
    with pytest.raises(UnknownPolicyError) as exc:
        agents.make_policy("cartpole/nope", env)
    assert "cartpole/tsmc" in str(exc.value)


def test_unknown_gain_is_type_error():
    env = gym.make("smc_gym/CartPole-v0")
    with pytest.raises(TypeError, match="gamma2"):
        agents.make_policy("cartpole/tsmc", env, gamma2=1.0)
    pol = agents.make_policy("cartpole/tsmc", env, gamma=2.0)
    assert pol.gains.gamma == 2.0


def test_every_registered_policy_has_reset_and_act():
    for name in agents.list_policies("cartpole"):
        env = gym.make("smc_gym/CartPole-v0")
        pol = agents.make_policy(name, env)
        obs, _ = env.reset(seed=0)
        pol.reset()
        a = pol.act(obs)
        assert env.action_space.contains(np.clip(a, -50, 50)) and np.isfinite(a).all()


def test_sb3_adapter_through_sb3_evaluate_policy():
    """A scripted policy goes through SB3's own evaluation loop (a VecEnv of one env)."""
    venv = DummyVecEnv([lambda: gym.make("smc_gym/CartPole-v0", duration=1.0)])
    env0 = venv.envs[0]
    pred = agents.SB3Predictor(agents.make_policy("cartpole/ftsmc_sta", env0))
    mean, std = evaluate_policy(pred, venv, n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and mean < 0  # negative quadratic tracking reward


def test_sb3_adapter_resets_on_episode_start():
    env = gym.make("smc_gym/CartPole-v0")
    pol = agents.make_policy("cartpole/ftsmc_sta", env)
    pred = agents.SB3Predictor(pol)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        a, _ = pred.predict(obs, episode_start=np.array([False]))
        obs, *_ = env.step(a)
    assert pol.state != [0.0, 0.0]
    pred.predict(obs, episode_start=np.array([True]))
    # reset happened before acting: one step of the integrators from zero
    fresh = agents.make_policy("cartpole/ftsmc_sta", env)
    fresh.act(obs)
    assert pol.state == fresh.state
