"""USV formation envs: PettingZoo API (parallel + AEC), the single-agent Gymnasium view,
determinism, infos, observation layout, the scenarios' graph checks and bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import smc_gym  # noqa: F401 - registers the ids
from agents import make_policy
from agents.usv import PerAgentPolicy, StackedPolicy
from agents.usv.multi import run_parallel
from smc_gym.dynamics import usv as dyn
from smc_gym.envs import usv_formation_v0
from smc_gym.envs.usv_formation import USVFormationParallelEnv
from smc_gym.errors import ConfigError, InvalidActionError
from smc_gym.scenarios import get_scenario, list_scenarios
from smc_gym.scenarios.usv import adjacency_from_edges, formation_scenario

INFO_KEYS = {"t", "state", "reference", "formation_error", "control", "disturbance", "diverged"}


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


# ------------------------------------------------------------------------- PettingZoo API
def test_module_layout():
    par = usv_formation_v0.parallel_env()
    raw = usv_formation_v0.raw_env()
    aec = usv_formation_v0.env()
    assert isinstance(par, USVFormationParallelEnv) and isinstance(raw, USVFormationParallelEnv)
    assert isinstance(aec.unwrapped, USVFormationParallelEnv) or hasattr(aec, "agent_iter")
    assert par.possible_agents == ["usv_1", "usv_2"]
    assert par.metadata["name"] == "usv_formation_v0"


@pytest.mark.parametrize("scenario", ["usv_paper_ex1", "usv_triangle3"])
def test_parallel_api(scenario):
    parallel_api_test(usv_formation_v0.parallel_env(scenario=scenario), num_cycles=300)


def test_spaces_cached_float64_and_limits():
    env = usv_formation_v0.parallel_env(scenario="usv_triangle3")
    for a in env.possible_agents:
        assert env.action_space(a) is env.action_space(a)
        assert env.observation_space(a) is env.observation_space(a)
        sp = env.action_space(a)
        assert sp.dtype == np.float64 and env.observation_space(a).dtype == np.float64
        np.testing.assert_array_equal(sp.high, [2500.0, 2500.0, 1000.0])
        np.testing.assert_array_equal(sp.low, [-2500.0, -2500.0, -1000.0])
    # triangle3: max in-degree 2 -> 13 + 24 = 37 entries for every agent
    assert {env.observation_space(a).shape for a in env.possible_agents} == {(37,)}
    obs, _ = env.reset(seed=0)
    assert env.state().shape == env.state_space.shape == (9 * 3 + 10,)
    with pytest.raises(KeyError, match="usv_9"):
        env.action_space("usv_9")


# ----------------------------------------------------------------------------- single view
def test_single_agent_view_check_env_and_facts():
    env = gym.make("smc_gym/USVFormation-v0")
    check_env(env.unwrapped, skip_render_check=True)
    u = env.unwrapped
    assert u.dt == 0.01 and u.nominal.n_followers == 2
    assert env.action_space.shape == (6,) and env.observation_space.shape == (74,)
    obs, info = env.reset(seed=3)
    for k in ("state", "reference", "formation_error", "control", "disturbance"):
        assert info[k].shape == ({"state": 12, "disturbance": 12}.get(k, 6),)
    assert set(info["agents"]) == {"usv_1", "usv_2"}
    with pytest.raises(ValueError, match=r"smc_gym/USVFormation-v0.*\(6,\)"):
        env.step(np.zeros(3))
    with pytest.raises(InvalidActionError, match="finite"):
        env.step(np.full(6, np.nan))


def test_single_view_render_rgb_array():
    env = gym.make("smc_gym/USVFormation-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(6))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0
    env.close()


def test_stacked_policy_equals_per_agent_controllers():
    single = gym.make("smc_gym/USVFormation-v0")
    par = usv_formation_v0.parallel_env()
    sp = make_policy("usv/asofntsmc", single)
    pp = make_policy("usv/asofntsmc", par)
    assert isinstance(sp, StackedPolicy) and isinstance(pp, PerAgentPolicy)
    o1, _ = single.reset(seed=0)
    o2, _ = par.reset(seed=0)
    for _ in range(150):
        a1 = sp.act(o1)
        a2 = pp.act(o2)
        np.testing.assert_array_equal(a1, np.concatenate([a2["usv_1"], a2["usv_2"]]))
        o1, r1, *_ = single.step(a1)
        o2, r2, *_ = par.step(a2)
        assert r1 == pytest.approx(sum(r2.values()), abs=1e-12)
    np.testing.assert_array_equal(o1, np.concatenate([o2["usv_1"], o2["usv_2"]]))


# ------------------------------------------------------------------------- determinism
def _run(seed, scenario="usv_train", n=50):
    env = usv_formation_v0.parallel_env(scenario=scenario)
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [np.concatenate([obs[a] for a in env.possible_agents])]
    for _ in range(n):
        acts = {a: rng.uniform(-500, 500, 3) for a in env.agents}
        obs, rew, *_ = env.step(acts)
        out.append(np.concatenate([obs[a] for a in env.possible_agents] + [list(rew.values())]))
    return out, infos


def test_determinism_and_seed_sensitivity():
    a, ia = _run(7)
    b, ib = _run(7)
    c, ic = _run(8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[0], c[0])
    assert 0.0 <= ia["usv_1"]["disturbance_scale"] <= 2.0
    assert ia["usv_1"]["disturbance_scale"] != ic["usv_1"]["disturbance_scale"]
    # reset without a seed continues the stream: a new draw
    env = usv_formation_v0.parallel_env(scenario="usv_train")
    o1, _ = env.reset(seed=7)
    o2, _ = env.reset()
    assert not np.allclose(o1["usv_1"], o2["usv_1"])


# ------------------------------------------------------------------------------ infos
def test_infos_at_reset_and_after_a_step():
    env = usv_formation_v0.parallel_env()
    obs, infos = env.reset(seed=0)
    for a in env.possible_agents:
        assert INFO_KEYS <= set(infos[a])
        assert infos[a]["t"] == 0.0
        np.testing.assert_array_equal(infos[a]["control"], 0.0)
        assert infos[a]["state"].shape == (6,) and infos[a]["disturbance"].shape == (6,)
    # docs/usv.md#scenario-table check values
    np.testing.assert_allclose(infos["usv_1"]["formation_error"], [0.964, -2.000, 1.047], atol=5e-4)
    np.testing.assert_allclose(infos["usv_2"]["formation_error"], [3.964, -2.000, 1.833], atol=5e-4)
    np.testing.assert_allclose(infos["usv_1"]["reference"], [-math.sqrt(48), 7.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(infos["usv_1"]["disturbance"][:3], [100.0, 200.0, 50.0])
    np.testing.assert_allclose(infos["usv_1"]["disturbance"][3:], [20.0, 0.0, 0.0])  # nu = 0
    infos["usv_1"]["state"][:] = 99.0  # fresh arrays: mutating an info changes nothing
    x_before = env.state()[:6].copy()
    acts = {"usv_1": np.array([3000.0, -100.0, 50.0]), "usv_2": np.array([0.0, 0.0, -2000.0])}
    obs, rew, term, trunc, infos = env.step(acts)
    assert infos["usv_1"]["t"] == pytest.approx(0.01)
    np.testing.assert_array_equal(infos["usv_1"]["control"], [2500.0, -100.0, 50.0])  # clipped
    np.testing.assert_array_equal(infos["usv_2"]["control"], [0.0, 0.0, -1000.0])
    assert not np.allclose(infos["usv_1"]["state"], x_before)
    eta_l = np.array([3 * math.sin(0.01), 3 * math.cos(0.01), -0.01])
    np.testing.assert_allclose(infos["usv_2"]["reference"], eta_l + [-math.sqrt(48), -4, 0], atol=1e-12)
    assert infos["usv_1"]["control"] is not infos["usv_2"]["control"]
    # reward formula of the env card
    z, u = infos["usv_1"]["formation_error"], infos["usv_1"]["control"]
    expect = -0.01 * (z[0] ** 2 + z[1] ** 2 + (z[2] / 0.2) ** 2 + 0.01 * np.sum((u / [2500, 2500, 1000]) ** 2))
    assert rew["usv_1"] == pytest.approx(expect, rel=1e-12)


def test_observation_layout_paper_and_padding():
    env = usv_formation_v0.parallel_env()
    obs, infos = env.reset(seed=0)
    o = obs["usv_1"]
    np.testing.assert_allclose(o[0:3], [-3.0, 3.0, 5 * math.pi / 6])
    # measured acceleration at reset = etaddot under tau = 0 (only tau_w - Deltad acts)
    x = infos["usv_1"]["state"]
    f = dyn.rhs(0.0, x.tolist(), [0.0, 0.0, 0.0], dyn.USVParams(), 1.0, 1)
    np.testing.assert_allclose(o[6:9], dyn.accel(math.cos(x[2]), math.sin(x[2]), f[3:], x[3:]), atol=1e-12)
    # slot 0: the leader, w = 1/2, eta_L + E_1L, etadot_L, etaddot_L
    np.testing.assert_allclose(o[9:12], [1.0, 1.0, 0.5])
    np.testing.assert_allclose(o[12:21], [-math.sqrt(48), 7.0, 0.0, 3.0, 0.0, -1.0, 0.0, -3.0, 0.0], atol=1e-12)
    # slot 1: follower 2, eta_2 + E_12 with E_12 = [0, 8, 0]
    np.testing.assert_allclose(o[21:24], [1.0, 0.0, 0.5])
    np.testing.assert_allclose(o[24:27], [-1.0, 3.0, math.pi], atol=1e-12)
    np.testing.assert_allclose(o[33:37], [-3.0, 0.0, 0.0, 0.0], atol=1e-12)  # leader jerk, t
    # triangle3: follower 2 hears only follower 1; its second slot is zero padding
    env3 = usv_formation_v0.parallel_env(scenario="usv_triangle3")
    obs3, infos3 = env3.reset(seed=0)
    o2 = obs3["usv_2"]
    np.testing.assert_allclose(o2[9:12], [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(o2[21:33], 0.0)
    assert env3.nominal.neighbours == ((0, 3), (1,), (1, 2))
    # z from the observation equals the env's formation error
    for a in env3.possible_agents:
        o = obs3[a]
        z = o[0:3] - sum(o[11 + 12 * k] * o[12 + 12 * k:15 + 12 * k] for k in range(2))
        np.testing.assert_allclose(z, infos3[a]["formation_error"], atol=1e-12)


def test_divergence_ends_all_agents(monkeypatch):
    monkeypatch.setenv("SMC_GYM_JIT", "off")  # the pure-Python rhs is patched (test_jit checks the kernel)
    env = usv_formation_v0.parallel_env()
    obs0, _ = env.reset(seed=0)
    env.step({a: np.zeros(3) for a in env.agents})
    last = {a: o.copy() for a, o in env._per_agent(env._last_obs).items()}
    env._f = lambda t, x, u: (float("nan"),) * 6
    obs, rew, term, trunc, infos = env.step({a: np.zeros(3) for a in env.agents})
    assert all(term.values()) and not any(trunc.values())
    assert all(infos[a]["diverged"] for a in infos) and env.agents == []
    for a in obs:
        np.testing.assert_array_equal(obs[a], last[a])
        assert np.isfinite(obs[a]).all() and np.isfinite(infos[a]["state"]).all()


def test_truncation_at_duration():
    env = usv_formation_v0.parallel_env(duration=0.05)
    env.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, infos = env.step({a: np.zeros(3) for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    assert infos["usv_1"]["t"] == pytest.approx(0.05)
    with pytest.raises(gym.error.ResetNeeded):
        env.step({})


# --------------------------------------------------------------------------- bad input
def test_bad_actions_are_clear_errors():
    env = usv_formation_v0.parallel_env()
    env.reset(seed=0)
    ok = np.zeros(3)
    with pytest.raises(InvalidActionError, match=r"agent 'usv_2'.*shape \(3,\)"):
        env.step({"usv_1": ok, "usv_2": np.zeros(4)})
    with pytest.raises(ValueError, match=r"agent 'usv_1'.*finite"):
        env.step({"usv_1": np.array([0.0, np.inf, 0.0]), "usv_2": ok})
    with pytest.raises(InvalidActionError, match=r"unknown or finished agent\(s\) \['usv_7'\]"):
        env.step({"usv_1": ok, "usv_2": ok, "usv_7": ok})
    with pytest.raises(InvalidActionError, match=r"no action for live agent\(s\) \['usv_2'\]"):
        env.step({"usv_1": ok})
    with pytest.raises(InvalidActionError, match="must be a dict"):
        env.step(np.zeros(6))
    assert env.t == 0.0  # nothing advanced


def test_graph_without_spanning_tree_is_a_config_error():
    adj = adjacency_from_edges(4, [("L", 1), (1, 2), (3, 4), (4, 3)])
    with pytest.raises(ConfigError, match=r"not reachable from the leader.*\['usv_3', 'usv_4'\]|\['usv_3', 'usv_4'\].*not reachable"):
        formation_scenario("cut", adj, [(-4, 0, 0), (-8, 0, 0), (-4, 4, 0), (-4, -4, 0)], [0.0] * 24)
    with pytest.raises(ConfigError, match="at least 2 followers"):
        formation_scenario("one", ((0, 0), (1, 0)), [(-4, 0, 0)], [0.0] * 6)
    with pytest.raises(ConfigError, match="3x3"):
        formation_scenario("shape", ((0, 0), (1, 0)), [(-4, 0, 0), (-8, 0, 0)], [0.0] * 12)
    with pytest.raises(ConfigError, match="12 entries|6 N = 12"):
        formation_scenario("x0", adjacency_from_edges(2, [("L", 1), ("L", 2)]), [(-4, 0, 0), (-8, 0, 0)], [0.0] * 6)


def test_settings_and_scenarios():
    assert set(list_scenarios("usv")) >= {
        "usv_paper_ex1", "usv_paper_ex1_pos", "usv_paper_ex1_alt4", "usv_nominal", "usv_triangle3", "usv_train",
    }
    env = usv_formation_v0.parallel_env(scenario="usv_nominal")
    _, infos = env.reset(seed=0)
    np.testing.assert_array_equal(infos["usv_1"]["disturbance"], 0.0)
    env = usv_formation_v0.parallel_env(scenario="usv_nominal", disturbance_scale=2.0, deltaD_mode="off")
    _, infos = env.reset(seed=0)
    np.testing.assert_allclose(infos["usv_1"]["disturbance"], [200.0, 400.0, 100.0, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="deltaD_mode"):
        usv_formation_v0.parallel_env(deltaD_mode="matrix")
    with pytest.raises(TypeError, match="unknown keyword"):
        usv_formation_v0.parallel_env(wind=3.0)
    assert get_scenario("usv_train", "usv").random
    # a user-built scenario object works as well (N = 4 on a chain)
    sc = formation_scenario(
        "chain4", adjacency_from_edges(4, [("L", 1), (1, 2), (2, 3), (3, 4)]),
        [(-4.0 * i, 0.0, 0.0) for i in range(1, 5)], [v for i in range(4) for v in (-4.0 * (i + 1), 3.0, 0.0, 0, 0, 0)],
    )
    env = usv_formation_v0.parallel_env(scenario=sc)
    obs, _ = env.reset(seed=0)
    assert env.possible_agents == ["usv_1", "usv_2", "usv_3", "usv_4"] and obs["usv_4"].shape == (25,)


def test_policy_registry_for_agents():
    env = usv_formation_v0.parallel_env()
    for name in ("usv/asofntsmc", "usv/asontsmc", "usv/nftsmc39"):
        p = make_policy(name, env, agent="usv_2")
        obs, _ = env.reset(seed=0)
        u = p.act(obs["usv_2"])
        assert u.shape == (3,) and np.isfinite(u).all()
    with pytest.raises(TypeError, match="unknown keyword"):
        make_policy("usv/asofntsmc", env, agent="usv_1", K9=1.0)
    with pytest.raises(KeyError, match="usv_5"):
        make_policy("usv/nftsmc39", env, agent="usv_5")
    tr = run_parallel(env, "usv/nftsmc39", seed=0, max_steps=20)
    assert tr["usv_1"].controls.shape == (20, 3) and tr.t.shape == (21,)


def test_single_view_position_index_pairs_state_with_reference():
    import gymnasium as gym
    import numpy as np

    env = gym.make("smc_gym/USVFormation-v0")
    obs, info = env.reset(seed=0)
    idx = list(env.unwrapped.position_index)
    assert len(idx) == info["reference"].shape[0] == 6
    # the per-follower slot error eta_i - (eta_L + E_iL) at t_0 (followers start off their slots)
    e = info["state"][idx] - info["reference"]
    assert np.all(np.isfinite(e)) and np.abs(e).max() > 0.5
