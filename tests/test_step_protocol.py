"""The one step protocol (smc_gym.envs.step) and the one USV task (smc_gym.envs.usv_task)."""

import math

import numpy as np

from smc_gym.backend import ARRAY, SCALAR
from smc_gym.envs import step as sp
from smc_gym.envs import usv_task


def test_divergence_scalar_reasons():
    b = (1.0, 2.0)
    assert sp.divergence([0.5, -2.0], b) is None
    assert sp.divergence([1.5, 0.0], b) == "state_bounds"
    assert sp.divergence([1.5, math.nan], b) == "non_finite"  # any non-finite entry wins
    assert sp.divergence([math.inf, 0.0], (1e300, 1e300)) == "non_finite"


def test_divergence_array_matches_scalar_per_env():
    bounds = (1.0, 2.0)
    cols = [[0.5, -2.0], [1.5, 0.0], [1.5, math.nan], [math.inf, 0.0]]
    x = np.array(cols).T  # (n_state, N)
    nf, beyond = sp.divergence(x, np.array(bounds)[:, None], ARRAY)
    for i, c in enumerate(cols):
        r = sp.divergence(c, bounds, SCALAR)
        assert (r == "non_finite") == nf[i] and (r == "state_bounds") == beyond[i]
    nf, beyond = sp.divergence(x, None, ARRAY)
    assert nf.tolist() == [False, False, True, True] and not beyond.any()


def test_episode_end_scalar_and_array_agree():
    cases = [(ok, task, k) for ok in (True, False) for task in (True, False) for k in (3, 5)]
    ok, task, k = (np.array(v) for v in zip(*cases))
    term, trunc = sp.episode_end(ok, task, k, 5, ARRAY)
    for i, (o, t, kk) in enumerate(cases):
        assert sp.episode_end(o, t, kk, 5, SCALAR) == (term[i], trunc[i])
        assert not (term[i] and trunc[i])


def test_outcome_masks_diverged_and_resetting_envs():
    live = np.array([True, True, False, True])
    bad = np.array([False, True, True, False])
    obs, last = np.arange(8.0).reshape(4, 2), -np.ones((4, 2))
    o, r, term, trunc, div = sp.outcome(live, bad, obs, last, np.full(4, -1.0), np.array([False, False, False, True]),
                                        np.array([9, 9, 0, 2]), 9, ARRAY)
    assert o.tolist() == [[0, 1], [-1, -1], [4, 5], [6, 7]]
    assert r.tolist() == [-1.0, 0.0, 0.0, -1.0]
    assert term.tolist() == [False, True, False, True]
    assert trunc.tolist() == [True, False, False, False]
    assert div.tolist() == [False, True, False, False]


def test_outcome_scalar_is_the_array_rule_per_env():
    cases = [(bad, task, k) for bad in (True, False) for task in (True, False) for k in (3, 5)]
    last = np.array([-1.0, -2.0])
    bad, task, k = (np.array(v) for v in zip(*cases))
    n = len(cases)
    obs = np.arange(2.0 * n).reshape(n, 2)
    o, r, term, trunc, div = sp.outcome(np.ones(n, bool), bad, obs, np.tile(last, (n, 1)), np.full(n, 0.5), task, k, 5)
    for i, (b, t, kk) in enumerate(cases):
        os_, rs, ts, trs, ds = sp.outcome(True, b, None if b else obs[i], last, 0.5, t, kk, 5, SCALAR)
        assert os_.tolist() == o[i].tolist() and rs == r[i] and (ts, trs, ds) == (term[i], trunc[i], div[i])
        if b:
            assert os_ is not last  # a copy of the last finite observation


def test_state_check_gives_the_reason_on_both_backends():
    assert sp.state_check([0.0, 0.0], (1.0, 1.0)) == (False, False)
    assert sp.state_check([2.0, 0.0], (1.0, 1.0)) == (True, True)
    assert sp.state_check([2.0, math.nan], (1.0, 1.0)) == (True, False)
    bad, beyond = sp.state_check(np.array([[0.0, 2.0, 2.0], [0.0, 0.0, math.nan]]), np.ones((2, 1)), ARRAY)
    assert bad.tolist() == [False, True, True] and beyond.tolist() == [False, True, False]
    assert [sp.reason(b) for b in (True, False)] == ["state_bounds", "non_finite"]


def test_the_protocol_control_flow_exists_once():
    """Only smc_gym.envs.step.protocol_step calls the protocol's hooks: no env has a second flow."""
    import pathlib
    import re

    import smc_gym

    hooks = re.compile(r"\._(integrate|diverges|commit|step_infos)\(")
    callers = sorted(str(f.relative_to(pathlib.Path(smc_gym.__file__).parent))
                     for f in pathlib.Path(smc_gym.__file__).parent.rglob("*.py") if hooks.search(f.read_text()))
    assert callers == ["envs/step.py"]
    src = pathlib.Path(sp.__file__).read_text()
    assert len(hooks.findall(src)) == 4  # each hook called once, in protocol_step


def _force_divergence(env):
    """Make the state check of ``env``'s next step fail (beyond the bounds) through its hook."""
    scalar = not hasattr(env, "num_envs")

    def diverges(x_new, extra):
        if scalar:
            return True, True
        ones = np.ones(env.num_envs, dtype=bool)
        return ones, ones

    env._diverges = diverges


def test_every_env_steps_through_the_one_flow(monkeypatch):
    """A failing state check (the hook) ends the episode the protocol's way in every env type
    (the pure-Python plants: the flow is the same with compiled ones, and nothing compiles here)."""
    import gymnasium as gym

    monkeypatch.setenv("SMC_GYM_JIT", "off")

    import smc_gym  # noqa: F401 - registers the ids
    from smc_gym.envs import usv_formation_v0

    single = gym.make("smc_gym/QTRAttitude-v0").unwrapped
    view = gym.make("smc_gym/USVFormation-v0").unwrapped
    for env, hooked in ((single, single), (view, view.par)):
        obs0, _ = env.reset(seed=0)
        _force_divergence(hooked)
        obs, r, te, tr, info = env.step(np.zeros(env.action_space.shape))
        assert te and not tr and r == 0.0 and info["diverged"] and info["termination"] == "state_bounds"
        assert np.array_equal(obs, obs0) and obs is not obs0
    par = usv_formation_v0.parallel_env()
    par.reset(seed=0)
    _force_divergence(par)
    _, rews, te, tr, infos = par.step({a: np.zeros(3) for a in par.agents})
    assert all(te.values()) and not any(tr.values()) and set(rews.values()) == {0.0}
    assert all(i["diverged"] and i["termination"] == "state_bounds" for i in infos.values()) and par.agents == []
    for env_id in ("smc_gym/QTRAttitude-v0", "smc_gym/USVFormation-v0"):
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        obs0, _ = venv.reset(seed=0)
        _force_divergence(venv)
        obs, r, te, tr, info = venv.step(np.zeros(venv.action_space.shape))
        assert te.all() and not tr.any() and (r == 0.0).all() and info["diverged"].all()
        assert np.array_equal(obs, obs0)


def test_observation_layout_constants_live_in_one_place():
    from agents.usv import common
    from smc_gym.envs import usv_formation

    assert common.OWN is usv_task.OWN and common.SLOT is usv_task.SLOT
    assert usv_formation.OWN is usv_task.OWN and usv_formation.USVNominal is usv_task.USVNominal


def test_usv_task_array_equals_scalar_bitwise():
    """One observation / z / reward function: N scalar evaluations equal one ARRAY evaluation."""
    from smc_gym.scenarios.usv import SCENARIOS

    sc = next(s for s in SCENARIOS.values() if s.n_followers == 3)
    task = usv_task.FormationTask(sc.adjacency, sc.offsets)
    rng = np.random.default_rng(0)
    N, n = 4, task.n_followers
    X, A, U = rng.normal(size=(N, n, 6)), rng.normal(size=(N, n, 3)), rng.normal(size=(N, n, 3)) * 100
    L, T = rng.normal(size=(N, 4, 3)), rng.uniform(0, 5, N)
    flat_b, zs_b = task.observe([list(X[:, i].T) for i in range(n)], [list(A[:, i].T) for i in range(n)],
                                [list(L[:, j].T) for j in range(4)], T, task.constants(lambda v: np.full(N, v)), ARRAY)
    rew_b = task.rewards(zs_b, [list(U[:, i].T) for i in range(n)], 0.01)
    obs_b = np.array(flat_b).T
    for e in range(N):
        flat, zs = task.observe(X[e].tolist(), A[e].tolist(), L[e].tolist(), float(T[e]), task.constants(), SCALAR)
        assert len(flat) == n * task.obs_size
        assert np.array_equal(np.array(flat), obs_b[e])
        assert np.array_equal(np.array(zs), np.array(zs_b)[:, :, e])
        assert np.array_equal(np.array(task.rewards(zs, U[e].tolist(), 0.01)), np.array(rew_b)[:, e])


def test_observed_earth_velocity_is_r_psi_nu():
    x = [1.0, 2.0, 0.3, 0.5, -0.2, 0.1]
    task = usv_task.FormationTask(((0.0, 0.0), (1.0, 0.0)), ((0.0, 1.0, 0.0),))
    flat, _ = task.observe([x], [[0.0] * 3], [[0.0] * 3] * 4, 0.0, task.constants())
    c, s = math.cos(x[2]), math.sin(x[2])
    want = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array(x[3:])
    assert np.allclose(flat[3:6], want, rtol=0, atol=1e-15)
