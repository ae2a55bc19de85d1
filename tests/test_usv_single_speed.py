"""The single-agent USV view's stacked baseline in one compiled call (agents.usv.common.StackedPolicy,
agents.usv.kernel.stacked_act; issue #22) gives the pure-Python floats bit for bit, and its
followers' internal states behave as one controller each: readable, reset one by one, driven by a
follower's own ``act``, pickled and deep-copied mid-episode.
"""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import jit

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba not installed (the fast extra)")


def _episode(monkeypatch, mode, name="usv/asofntsmc", n=400, **gains):
    """Observations, actions and follower states of one run with ``SMC_GYM_JIT=mode``; at step 150 the
    first follower alone is reset, at step 250 the second acts once on its own slice, at 300 all reset."""
    monkeypatch.setenv(jit.ENV_VAR, mode)
    env = gym.make("smc_gym/USVFormation-v0", scenario="usv_train")
    obs, _ = env.reset(seed=5)
    pol = agents.make_policy(name, env, **gains)
    m = env.unwrapped.n_obs
    rows = []
    for k in range(n):
        if k == 150:
            pol.policies[0].reset()
        if k == 250:
            rows.append(pol.policies[1].act(obs[m:]))
        if k == 300:
            pol.reset()
        a = pol.act(obs)
        rows += [a, *(np.asarray(p.state, dtype=np.float64) for p in pol.policies)]
        obs, r, te, tr, _ = env.step(a)
        rows.append(obs)
        if te or tr:
            break
    return rows, pol


@needs_numba
@pytest.mark.parametrize("name, gains", [("usv/asofntsmc", {}), ("usv/asontsmc", {"anti_windup": False})])
def test_stacked_compiled_call_equals_pure_python(monkeypatch, name, gains):
    on, pol = _episode(monkeypatch, "on", name, **gains)
    assert pol._kernel is not None  # the one compiled call ran
    off, pol_off = _episode(monkeypatch, "off", name, **gains)
    assert pol_off._kernel is None
    assert len(on) == len(off) > 1000
    for a, b in zip(on, off):
        np.testing.assert_array_equal(a, b)


def _compiled_asofntsmc(monkeypatch):
    """(env, first observation, usv/asofntsmc) on the default USV env, the jit on."""
    monkeypatch.setenv(jit.ENV_VAR, "on")
    env = gym.make("smc_gym/USVFormation-v0")
    obs, _ = env.reset(seed=0)
    return env, obs, agents.make_policy("usv/asofntsmc", env)


@needs_numba
def test_stacked_policy_pickles_and_copies_mid_episode(monkeypatch):
    env, obs, pol = _compiled_asofntsmc(monkeypatch)
    for _ in range(40):
        obs, *_ = env.step(pol.act(obs))
    clones = [pickle.loads(pickle.dumps(pol)), copy.deepcopy(pol)]
    for c in clones:
        assert [list(p.state) for p in c.policies] == [list(p.state) for p in pol.policies]
    want = [pol.act(obs) for _ in range(5)]
    for c in clones:
        np.testing.assert_array_equal(np.array([c.act(obs) for _ in range(5)]), np.array(want))
        assert [list(p.state) for p in c.policies] == [list(p.state) for p in pol.policies]


@needs_numba
def test_stacked_policy_rejects_a_wrong_observation_shape(monkeypatch):
    _, obs, pol = _compiled_asofntsmc(monkeypatch)
    with pytest.raises(ValueError, match=r"shape \(74,\).*\(37,\)"):
        pol.act(obs[:37])
