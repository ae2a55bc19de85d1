"""Action repeat for pure RL (issue #19) and the action penalty's seconds per agent step.

* :class:`train.shaping.ActionRepeat` on a plain env: the agent's action held for ``repeat``
  control steps, rewards summed, the agent step ending at the first terminated / truncated
  control step inside the block, ``agent_period`` = repeat;
* :func:`train.envs.make_single_env` wraps pure RL with it (``action_repeat`` > 1) and refuses
  it on a residual id;
* :class:`agents.learned.RLPolicy` with ``action_repeat`` = k in ``policy.json`` calls its actor
  once per k ``act`` calls and holds the output (single and batched, per-env counters); a
  folder without the key acts as before (actor every call);
* :func:`train.shaping.agent_dt` finds ``agent_period`` through the wrapper chain: 10 x 1 ms on
  the QTR residual id under the shaping wrappers (the outermost wrapper alone gave 1 ms).
"""

from __future__ import annotations

import json
import shutil
import types

import gymnasium as gym
import numpy as np
import pytest

import smc_gym  # noqa: F401 - registers the ids
from smc_gym.errors import ConfigError
from train.envs import make_single_env
from train.native import BatchShaping
from train.run_config import FIELDS, RunConfig
from train.shaping import (
    AbsErrorPenalty,
    ActionPenalty,
    ActionRepeat,
    ChatterPenalty,
    agent_dt,
    agent_period,
)
from train.targets import resolve_env, target_of


class Counter(gym.Env):
    """Reward k at control step k (1, 2, ...); terminates after ``end`` steps or truncates after ``trunc``."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, end: int = 10**9, trunc: int = 10**9) -> None:
        self.end, self.trunc, self.k, self.actions = end, trunc, 0, []

    def reset(self, *, seed=None, options=None):
        self.k, self.actions = 0, []
        return np.zeros(1), {}

    def step(self, action):
        self.k += 1
        self.actions.append(float(np.asarray(action)[0]))
        return np.array([float(self.k)]), float(self.k), self.k >= self.end, self.k >= self.trunc, {"k": self.k}


def test_action_repeat_sums_rewards_and_holds_the_action():
    env = ActionRepeat(Counter(), 4)
    assert env.agent_period == 4 and agent_period(env) == 4
    env.reset()
    obs, r, term, trunc, info = env.step(np.array([0.5], np.float32))
    assert r == 1 + 2 + 3 + 4 and obs[0] == 4 and info == {"k": 4, "control_steps": 4}
    assert not term and not trunc and env.unwrapped.actions == [0.5] * 4
    obs, r, *_ = env.step(np.array([-0.25], np.float32))
    assert r == 5 + 6 + 7 + 8 and env.unwrapped.actions[4:] == [-0.25] * 4


@pytest.mark.parametrize("kind", ["terminated", "truncated"])
def test_an_episode_ending_inside_a_block_ends_the_agent_step(kind):
    inner = Counter(end=6) if kind == "terminated" else Counter(trunc=6)
    env = ActionRepeat(inner, 4)
    env.reset()
    env.step(np.zeros(1))
    obs, r, term, trunc, info = env.step(np.zeros(1))
    assert r == 5 + 6 and info["control_steps"] == 2 and inner.k == 6  # steps 7, 8 never run
    assert (term, trunc) == ((True, False) if kind == "terminated" else (False, True))


def test_action_repeat_matches_stepping_the_plain_env_by_hand():
    """On the plain cart-pole: the same states, observation and summed reward as stepping the
    env ``repeat`` times with the same action (same seed)."""
    a = np.array([0.3], np.float32)
    held, plain = ActionRepeat(gym.make("smc_gym/CartPole-v0"), 3), gym.make("smc_gym/CartPole-v0")
    held.reset(seed=5)
    plain.reset(seed=5)
    for _ in range(4):
        obs, r, *_ = held.step(a)
        total = 0.0
        for _ in range(3):
            o2, r2, *_ = plain.step(a)
            total += float(r2)
        assert np.array_equal(obs, o2) and r == total


@pytest.mark.parametrize("value", [0, -2, 2.5, True, "10"])
def test_action_repeat_refuses_non_positive_integers(value):
    with pytest.raises(ConfigError, match="action_repeat must be an integer >= 1"):
        ActionRepeat(Counter(), value)


def test_make_single_env_wraps_pure_rl_and_refuses_a_residual_repeat():
    spec = resolve_env("smc_gym/QTRAttitude-v0", None)
    env = make_single_env(spec, "qtr_step", {"action_repeat": 10, "action_coef": 0.1, "chatter_coef": 0.01}, training=True)
    assert agent_period(env) == 10 and agent_dt(env) == pytest.approx(0.01)
    pen = env
    while not isinstance(pen, ActionPenalty):
        pen = pen.env
    assert pen._dt == pytest.approx(0.01)
    env.reset(seed=0)
    assert env.step(np.zeros(3, np.float32))[4]["t"] == pytest.approx(0.01)  # ten 1 ms control steps
    assert agent_period(make_single_env(spec, "qtr_step", {}, training=False)) == 1  # default: as today
    rspec = resolve_env("smc_gym/QTRAttitudeResidual-v0", None)
    with pytest.raises(ConfigError, match="action_repeat=10: pure RL on a plain id only"):
        target_of(rspec).make_env(rspec, {"action_repeat": 10}, "qtr_step", False)  # what train.validate builds
    # the library call itself keeps the residual id's own period (the base of a pure-RL run's comparison)
    assert agent_period(make_single_env(rspec, "qtr_step", {"action_repeat": 10}, training=False)) == 10
    with pytest.raises(ConfigError, match="action_repeat=10: pure RL on a plain id only"):
        target_of({"kind": "multiagent"}).make_env({"kind": "multiagent"}, {"action_repeat": 10}, None, False)


def test_agent_dt_reads_the_agent_period_through_the_wrapper_chain():
    """The bug: ``getattr(env, "agent_period")`` on the outermost shaping wrapper (gymnasium 1.x
    wrappers do not forward attributes) gave 1, so the residual ids' action term was weighted
    with 1 ms instead of 10 x 1 ms."""
    spec = resolve_env("smc_gym/QTRAttitudeResidual-v0", None)
    run = {"chatter_coef": 0.01, "abs_error_coef": 1.0, "action_coef": 0.1}
    env = make_single_env(spec, "qtr_step", run, training=True)
    assert isinstance(env.env, ChatterPenalty) or isinstance(env.env, AbsErrorPenalty)
    assert getattr(env.env, "agent_period", 1) == 1  # what the outermost-only read saw
    assert env._dt == pytest.approx(10 * 0.001) and agent_dt(env.env) == pytest.approx(0.01)
    # the native path's shaping (train.native.BatchShaping.of) reads the same chain
    typed = RunConfig.of(run)
    assert BatchShaping.of(typed, env, 2).dt == pytest.approx(0.01)
    assert BatchShaping.of(typed, make_single_env(resolve_env("smc_gym/CartPole-v0", None), None, run, True), 2).dt \
        == pytest.approx(0.01)  # the cart-pole's own dt, period 1


# ----------------------------------------------------------------------------- the policy
class CountingActor:
    def __init__(self, actor) -> None:
        self.actor, self.meta, self.calls = actor, actor.meta, []

    def __call__(self, obs):
        self.calls.append(np.array(obs, copy=True))
        return self.actor(obs)


def _folder(tmp_path, repeat):
    from agents.learned import seed_folder

    dst = tmp_path / f"qtr_rl_r{repeat}"
    if dst.exists():
        return dst
    shutil.copytree(seed_folder("qtr", "rl"), dst)
    if repeat is not None:
        meta = json.loads((dst / "policy.json").read_text())
        meta["action_repeat"] = repeat
        (dst / "policy.json").write_text(json.dumps(meta))
    return dst


def _episode(pol, n):
    env = gym.make("smc_gym/QTRAttitude-v0", scenario="qtr_step")
    obs, _ = env.reset(seed=0)
    pol.reset()
    out = []
    for _ in range(n):
        out.append(pol.act(obs))
        obs = env.step(out[-1])[0]
    return np.array(out)


def test_rl_policy_calls_its_actor_once_per_action_repeat_and_holds_it(tmp_path):
    from agents.learned import RLPolicy

    env = gym.make("smc_gym/QTRAttitude-v0", scenario="qtr_step")
    pol = RLPolicy(env, _folder(tmp_path, 10))
    assert pol.action_repeat == 10
    pol.actor = CountingActor(pol.actor)
    u = _episode(pol, 25)
    assert len(pol.actor.calls) == 3  # calls 0, 10, 20
    assert np.all(u[1:10] == u[0]) and np.all(u[11:20] == u[10]) and not np.array_equal(u[10], u[0])
    plain = RLPolicy(env, _folder(tmp_path, None))
    assert plain.action_repeat == 1
    a0 = plain.actor(pol.actor.calls[1])  # the held output is the actor's own action
    assert np.array_equal(u[10], plain._low + (a0 + 1.0) * 0.5 * (plain._high - plain._low))
    pol.reset()  # the counter restarts: the next call is an actor call
    pol.act(np.zeros(15))
    assert len(pol.actor.calls) == 4


def test_a_folder_without_the_key_acts_as_today(tmp_path):
    """No ``action_repeat`` in policy.json: the actor at every call, the shipped mapping."""
    from agents.learned import RLPolicy, SB3Actor

    env = gym.make("smc_gym/QTRAttitude-v0", scenario="qtr_step")
    pol = RLPolicy(env, _folder(tmp_path, None))
    pol.actor = CountingActor(pol.actor)
    u = _episode(pol, 12)
    assert len(pol.actor.calls) == 12
    ref = SB3Actor(_folder(tmp_path, None))
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    expect = [low + (ref(o) + 1.0) * 0.5 * (high - low) for o in pol.actor.calls]
    assert np.array_equal(u, np.array(expect))


def test_batched_rl_policy_holds_per_env(tmp_path):
    from agents.learned import RLPolicy

    box = gym.make("smc_gym/QTRAttitude-v0").action_space
    venv = types.SimpleNamespace(num_envs=3, single_action_space=box)
    pol = RLPolicy(venv, _folder(tmp_path, 3))
    pol.actor = CountingActor(pol.actor)
    rng = np.random.default_rng(0)
    outs = [pol.act(rng.normal(size=(3, 15)) * 0.1) for _ in range(2)]
    assert [c.shape[0] for c in pol.actor.calls] == [3]  # the first call for every env, then held
    assert np.array_equal(outs[0], outs[1])
    pol.reset([1])  # env 1 restarts: its actor runs at the next call, the others hold
    outs.append(pol.act(rng.normal(size=(3, 15)) * 0.1))
    assert [c.shape[0] for c in pol.actor.calls] == [3, 1]
    assert np.array_equal(outs[2][[0, 2]], outs[0][[0, 2]]) and not np.array_equal(outs[2][1], outs[0][1])
    pol.act(np.zeros((3, 15)))  # step 3 of envs 0 and 2: their new block
    assert [c.shape[0] for c in pol.actor.calls] == [3, 1, 2]


def test_rl_policy_refuses_a_bad_action_repeat(tmp_path):
    from agents.learned import RLPolicy

    with pytest.raises(ValueError, match="action_repeat"):
        RLPolicy(gym.make("smc_gym/QTRAttitude-v0"), _folder(tmp_path, 0))


@pytest.mark.skipif("action_repeat" not in FIELDS, reason="needs the run key in train/run_config.py "
                    "(RunConfig.action_repeat) and train/config.py (RUN_KEYS): see docs/training.md")
def test_native_members_hold_the_action():
    from train.native import build_native_vec_env

    spec = resolve_env("smc_gym/QTRAttitude-v0", None)
    run = {"action_repeat": 10, "train_scenarios": ["qtr_step"], "env_kwargs": {"duration": 0.05}}
    venv = build_native_vec_env(spec, run, 0, 2)
    assert venv.vec_backend == "sync"
    venv.reset()
    _, _, done, infos = venv.step(np.zeros((2, 3), np.float32))
    assert [i["control_steps"] for i in infos] == [10, 10] and not done.any()
    venv.close()
