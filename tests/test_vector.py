"""Native vector envs equal N single envs step by step; batched baselines equal N single ones."""

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401
from smc_gym.rollout import run_batched

try:
    from tests.test_env_contract import _available
except ImportError:  # pragma: no cover
    from test_env_contract import _available

VEC = {
    "smc_gym/CartPole-v0": ("cartpole_paper_case2_train", "cartpole/ftsmc_sta"),
    "smc_gym/QTRAttitude-v0": ("qtr_random_steps", "qtr/lfntsm_eso"),
    "smc_gym/QuanserHover3DOF-v0": ("hover_train", "hover/mstw"),
}
CASES = [(i, *v) for i, v in VEC.items() if _available(i)]


def _singles(env_id, scenario, seeds, actions, duration):
    out = []
    for j, s in enumerate(seeds):
        env = gym.make(env_id, scenario=scenario, duration=duration)
        obs, info = env.reset(seed=s)
        rec = {"obs": [obs], "state": [info["state"]], "rew": [], "term": [], "trunc": []}
        done = False
        for a in actions[:, j]:
            if done:  # NEXT_STEP autoreset: the next call resets, reward 0
                obs, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                obs, r, te, tr, info = env.step(a)
            done = te or tr
            rec["obs"].append(obs)
            rec["state"].append(info["state"])
            rec["rew"].append(r)
            rec["term"].append(te)
            rec["trunc"].append(tr)
        out.append({k: np.array(v) for k, v in rec.items()})
    return out


def _assert_equal_to_singles(V, S):
    """Vector records V (step, env, ...) equal the single-env records S[j] to 1e-12."""
    for j, rec in enumerate(S):
        for k in ("obs", "state", "rew"):
            np.testing.assert_allclose(V[k][:, j], rec[k], rtol=1e-12, atol=1e-12)
        for k in ("term", "trunc"):
            np.testing.assert_array_equal(V[k][:, j], rec[k])


@pytest.mark.parametrize("env_id,scenario,_", CASES)
def test_vector_equals_singles_with_autoreset(env_id, scenario, _):
    N, steps, duration = 3, 40, None
    venv0 = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario=scenario)
    duration = 15 * venv0.unwrapped.dt  # short episodes: several autoresets in 40 steps
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario=scenario, duration=duration)
    rng = np.random.default_rng(0)
    hi = venv.single_action_space.high
    actions = rng.uniform(-hi, hi, size=(steps, N, hi.shape[0])) * 0.3
    obs, info = venv.reset(seed=11)
    V = {"obs": [obs], "state": [info["state"]], "rew": [], "term": [], "trunc": []}
    for a in actions:
        obs, r, te, tr, info = venv.step(a)
        V["obs"].append(obs)
        V["state"].append(info["state"])
        V["rew"].append(r)
        V["term"].append(te)
        V["trunc"].append(tr)
    V = {k: np.array(v) for k, v in V.items()}
    S = _singles(env_id, scenario, [11 + i for i in range(N)], actions, duration)
    assert V["trunc"].any()  # autoreset exercised
    _assert_equal_to_singles(V, S)


@pytest.mark.parametrize("env_id,scenario,policy", CASES)
def test_batched_baseline_equals_single_baselines(env_id, scenario, policy):
    N, steps = 4, 60
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario=scenario)
    bpol = agents.make_policy(policy, venv)
    rec = run_batched(venv, bpol, steps, seed=5)
    for j in range(N):
        env = gym.make(env_id, scenario=scenario)
        pol = agents.make_policy(policy, env)
        obs, _ = env.reset(seed=5 + j)
        pol.reset()
        acts = []
        for _ in range(steps):
            a = pol.act(obs)
            acts.append(a)
            obs, *_ = env.step(a)
        np.testing.assert_allclose(rec["actions"][:, j], np.array(acts), rtol=1e-10, atol=1e-10)


def test_batched_policy_reset_selected_indices():
    venv = gym.make_vec("smc_gym/CartPole-v0", num_envs=3, vectorization_mode="vector_entry_point")
    pol = agents.make_policy("cartpole/ftsmc_sta", venv)
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        obs, *_ = venv.step(pol.act(obs))
    before = [c.copy() for c in pol.state]
    pol.reset(np.array([1]))
    assert all(c[1] == 0.0 for c in pol.state)
    assert all(c[0] == b[0] and c[2] == b[2] for c, b in zip(pol.state, before))


def test_vector_rejects_bad_actions():
    venv = gym.make_vec("smc_gym/CartPole-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="CartPole"):
        venv.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0], [np.nan]]))


@pytest.mark.parametrize("env_id,scenario,_", CASES)
def test_vector_equals_singles_when_episodes_end_at_different_times(env_id, scenario, _):
    """Env 0 is driven at full actuation until it ends early (termination or divergence) and
    restarts, so the envs' clocks differ: the hooks then get per-env time arrays instead of
    the shared float time of synchronous episodes. Both paths must agree with single envs."""
    N, steps = 3, 600
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario=scenario)
    hi = venv.single_action_space.high
    rng = np.random.default_rng(1)
    actions = rng.uniform(-hi, hi, size=(steps, N, hi.shape[0])) * 0.1
    actions[:, 0] = hi
    obs, info = venv.reset(seed=5)
    V = {"obs": [obs], "state": [info["state"]], "rew": [], "term": [], "trunc": []}
    desync = False
    for a in actions:
        obs, r, te, tr, info = venv.step(a)
        desync |= len(set(info["t"].tolist())) > 1
        for k, v in (("obs", obs), ("state", info["state"]), ("rew", r), ("term", te), ("trunc", tr)):
            V[k].append(v)
    V = {k: np.array(v) for k, v in V.items()}
    assert V["term"][:, 0].any() and desync  # env 0 ended early and the clocks differed
    S = _singles(env_id, scenario, [5 + i for i in range(N)], actions, None)
    _assert_equal_to_singles(V, S)


@pytest.mark.parametrize("env_id,scenario,policy", CASES)
def test_batched_policy_reset_never_writes_into_the_callers_observation(env_id, scenario, policy):
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", scenario=scenario)
    pol = agents.make_policy(policy, venv)
    obs, _ = venv.reset(seed=0)
    for _ in range(3):
        obs, *_ = venv.step(pol.act(obs))
    pol.act(obs)
    keep = obs.copy()
    pol.reset(np.array([1]))
    np.testing.assert_array_equal(obs, keep)


@pytest.mark.parametrize("env_id,scenario,_", CASES)
def test_reset_without_seed_continues_each_envs_stream(env_id, scenario, _):
    """reset() without a seed continues the generators (as single envs and SyncVectorEnv do)."""
    N = 2
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario=scenario)
    venv.reset(seed=3)
    obs2, info2 = venv.reset()
    for j in range(N):
        env = gym.make(env_id, scenario=scenario)
        env.reset(seed=3 + j)
        o, i = env.reset()
        np.testing.assert_allclose(obs2[j], o, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info2["state"][j], i["state"], rtol=1e-12, atol=1e-12)
