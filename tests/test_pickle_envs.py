"""Every env pickles and deep-copies mid-episode, and the copy continues bit for bit.

For each gym id (plain and residual), the native vector envs, the PettingZoo parallel env and
the single-agent USV view: reset, 50 random actions, then ``pickle.loads(pickle.dumps(env))``
and ``copy.deepcopy(env)``; the original and both copies then get the same 100 actions and
must return the same observations, rewards, flags and infos bit for bit (episode ends are
followed by ``reset()`` without a seed, so the copied random streams are checked too). On both
JIT paths (``SMC_GYM_JIT=off`` and compiled when numba is installed).
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import smc_gym  # noqa: F401
from smc_gym import jit
from smc_gym.registration import ENVS, RESIDUAL_ENVS

JIT_MODES = ["off", pytest.param("on", marks=pytest.mark.skipif(not jit.available(), reason="numba not installed"))]
WARMUP, CONTINUE = 50, 100


def same(a, b, where="") -> None:
    """a and b equal bit for bit (arrays: dtype, shape and bytes; floats: their bytes)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, (np.ndarray, float, np.floating)):
        x, y = np.asarray(a), np.asarray(b)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), where
    else:
        assert type(a) is type(b) and a == b, where


def _actions(space: gym.spaces.Box, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(space.low, space.high, size=(n, *space.shape))


def _run(envs, actions, step, reset) -> None:
    """Step every env of ``envs`` with the same actions; compare each result with the first's."""
    for k, a in enumerate(actions):
        outs = [step(e, a) for e in envs]
        for j, o in enumerate(outs[1:], 1):
            same(outs[0], o, f"step {k}, copy {j}")
        if reset is not None and reset(outs[0]):
            res = [e.reset() for e in envs]
            for j, o in enumerate(res[1:], 1):
                same(res[0], o, f"reset after step {k}, copy {j}")


def _check(env, actions, step, reset) -> None:
    _run([env], actions[:WARMUP], step, reset)
    clones = [env, pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    _run(clones, actions[WARMUP:], step, reset)


def _single_step(env, a):
    return env.step(a)


def _single_done(out) -> bool:
    return bool(out[2] or out[3])


@pytest.mark.parametrize("jit_mode", JIT_MODES)
@pytest.mark.parametrize("env_id", [*ENVS, *RESIDUAL_ENVS])
def test_single_env_pickles_and_continues(env_id, jit_mode, monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, jit_mode)
    env = gym.make(env_id)
    env.reset(seed=3)
    actions = _actions(env.action_space, WARMUP + CONTINUE, 7)
    _check(env, actions, _single_step, _single_done)
    env.close()


@pytest.mark.parametrize("jit_mode", JIT_MODES)
@pytest.mark.parametrize("env_id", list(ENVS))
def test_vector_env_pickles_and_continues(env_id, jit_mode, monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, jit_mode)
    env = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    env.reset(seed=11)
    actions = _actions(env.action_space, WARMUP + CONTINUE, 5)  # autoreset inside the env
    _check(env, actions, _single_step, None)
    env.close()


@pytest.mark.parametrize("jit_mode", JIT_MODES)
def test_pettingzoo_env_pickles_and_continues(jit_mode, monkeypatch):
    from smc_gym.envs import usv_formation_v0

    monkeypatch.setenv(jit.ENV_VAR, jit_mode)
    env = usv_formation_v0.parallel_env()
    env.reset(seed=2)
    agents = list(env.agents)
    per_agent = {a: _actions(env.action_space(a), WARMUP + CONTINUE, 13 + i) for i, a in enumerate(agents)}
    actions = [{a: per_agent[a][k] for a in agents} for k in range(WARMUP + CONTINUE)]

    def done(out) -> bool:
        return not env_agents_alive(out)

    def env_agents_alive(out) -> bool:
        _, _, term, trunc, _ = out
        return not any(term.values()) and not any(trunc.values())

    _check(env, actions, lambda e, a: e.step(a), done)
    env.close()
