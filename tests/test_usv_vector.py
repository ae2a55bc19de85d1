"""The USV formation's native vector env equals N single envs; batched baselines equal N single ones."""


import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from helpers import usv_edge_scenario

import agents
import smc_gym  # noqa: F401
from smc_gym.envs.usv_vector import USVFormationVectorEnv
from smc_gym.errors import InvalidActionError
from smc_gym.rollout import run_batched

ID = "smc_gym/USVFormation-v0"
TOL = dict(rtol=1e-12, atol=1e-12)
INFO_KEYS = ("t", "state", "reference", "formation_error", "control", "disturbance", "acceleration",
             "disturbance_scale", "diverged")


def _vec(n, **kw):
    return gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def _run_vector(venv, actions, seed):
    obs, info = venv.reset(seed=seed)
    rec = {"obs": [obs], "rew": [], "term": [], "trunc": [], "info": [info]}
    for a in actions:
        obs, r, te, tr, info = venv.step(a)
        for k, v in (("obs", obs), ("rew", r), ("term", te), ("trunc", tr), ("info", info)):
            rec[k].append(v)
    return rec


def _run_single(kw, actions, seed):
    """One gym.make env under Gymnasium's NEXT_STEP autoreset (reset on the call after the end)."""
    env = gym.make(ID, **kw)
    obs, info = env.reset(seed=seed)
    rec = {"obs": [obs], "rew": [], "term": [], "trunc": [], "info": [info]}
    done = False
    for a in actions:
        if done:
            obs, info = env.reset()
            r, te, tr = 0.0, False, False
        else:
            obs, r, te, tr, info = env.step(a)
        done = te or tr
        for k, v in (("obs", obs), ("rew", r), ("term", te), ("trunc", tr), ("info", info)):
            rec[k].append(v)
    return rec


def _assert_vector_equals_singles(kw, actions, seed):
    N = actions.shape[1]
    V = _run_vector(_vec(N, **kw), actions, seed)
    for j in range(N):
        S = _run_single(kw, actions[:, j], seed + j)
        np.testing.assert_allclose(np.array(V["obs"])[:, j], np.array(S["obs"]), **TOL)
        np.testing.assert_allclose(np.array(V["rew"])[:, j], np.array(S["rew"]), **TOL)
        np.testing.assert_array_equal(np.array(V["term"])[:, j], np.array(S["term"]))
        np.testing.assert_array_equal(np.array(V["trunc"])[:, j], np.array(S["trunc"]))
        for k in INFO_KEYS:
            np.testing.assert_allclose(
                np.array([inf[k][j] for inf in V["info"]], dtype=np.float64),
                np.array([inf[k] for inf in S["info"]], dtype=np.float64), err_msg=k, **TOL,
            )
        for iv, is_ in zip(V["info"], S["info"]):
            assert ("termination" in is_) == bool(iv.get("_termination", np.zeros(N, bool))[j])
            if "termination" in is_:
                assert iv["termination"][j] == is_["termination"]
    return V


def _actions(venv_like_hi, steps, N, scale, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-venv_like_hi, venv_like_hi, size=(steps, N, venv_like_hi.shape[0])) * scale


HI = _vec(1).single_action_space.high


# ------------------------------------------------------------ (1) vector = N single envs
@pytest.mark.parametrize(
    "kw",
    [
        dict(scenario="usv_train", duration=0.15),  # random initial states and disturbance scale
        dict(scenario="usv_paper_ex1", duration=0.12, disturbance_scale="random", deltaD_mode="diag-matrix"),
        dict(scenario="usv_triangle3", duration=0.1, disturbance_scale=0.5, substeps=4, dt=0.02),
    ],
    ids=["train", "paper-random-diag", "triangle3"],
)
def test_vector_equals_single_envs_with_autoreset(kw):
    N, steps = 3, 40
    actions = _actions(HI if kw["scenario"] != "usv_triangle3" else np.tile(HI[:3], 3), steps, N, 0.5, 0)
    V = _assert_vector_equals_singles(kw, actions, seed=11)
    trunc = np.array(V["trunc"])
    assert trunc.sum(axis=0).min() >= 2  # every env autoreset at least twice
    ds = np.array([inf["disturbance_scale"] for inf in V["info"]])
    if kw.get("disturbance_scale", "random") == "random":
        assert len(set(ds[0].tolist())) == N  # drawn per env from its own stream
        assert len(set(ds[:, 0].tolist())) > 1  # and redrawn at its autoresets


def test_divergence_ends_only_that_env_and_matches_single_envs():
    kw = dict(scenario=usv_edge_scenario())
    N, steps = 3, 60
    actions = np.zeros((steps, N, 6))
    actions[:, :, 0] = 2500.0  # full surge: north, out of the bounds
    V = _assert_vector_equals_singles(kw, actions, seed=2)
    term = np.array(V["term"])
    first = [int(np.flatnonzero(term[:, j])[0]) for j in range(N)]
    assert len(set(first)) > 1  # the envs diverged at different steps
    k, j = first[0] + 1, 0  # V["info"][k] is the info of the step at which env 0 diverged
    inf = V["info"][k]
    assert inf["diverged"][j] and inf["_termination"][j] and inf["termination"][j] == "state_bounds"
    assert inf["agents"]["usv_1"]["diverged"][j] and inf["agents"]["usv_1"]["termination"][j] == "state_bounds"
    np.testing.assert_array_equal(V["obs"][k][j], V["obs"][k - 1][j])  # the last finite observation
    assert V["rew"][k - 1][j] == 0.0 and not V["term"][k][j]  # reward 0; autoreset on the next call
    assert any(len(set(inf["t"].tolist())) > 1 for inf in V["info"])  # clocks differed: per-env time path
    assert all(np.isfinite(o).all() for o in V["obs"]) and all(np.isfinite(r).all() for r in V["rew"])


def test_non_finite_state_ends_that_env_only_and_nothing_non_finite_leaves():
    """A NaN injected into env 1's plant derivative at one step: env 1 ends as diverged
    ("non_finite") with its last finite observation and reward 0, is reset on the next call;
    envs 0 and 2 go on exactly as in an untouched vector env."""
    venv, ref = _vec(3).unwrapped, _vec(3).unwrapped
    orig, poison = venv._rhs, {"on": False}

    def rhs(k, t):
        f, t0 = orig(k, t)

        def g(tt, x, u):
            d = list(f(tt, x, u))
            if poison["on"]:
                d[3] = d[3] * 1.0
                d[3][:, 1] = np.nan
            return d

        return g, t0

    venv._rhs = rhs
    o, _ = venv.reset(seed=1)
    o_ref, _ = ref.reset(seed=1)
    first_obs = o[1].copy()
    acts = _actions(HI, 8, 3, 0.3, 2)
    for k, a in enumerate(acts):
        poison["on"] = k == 3
        prev = o
        o, r, te, tr, info = venv.step(a)
        o_ref, r_ref, *_ = ref.step(a)
        assert np.isfinite(o).all() and np.isfinite(r).all()
        assert np.isfinite(info["state"]).all() and np.isfinite(info["acceleration"]).all()
        np.testing.assert_array_equal(o[[0, 2]], o_ref[[0, 2]])
        np.testing.assert_array_equal(r[[0, 2]], r_ref[[0, 2]])
        if k == 3:
            assert te.tolist() == [False, True, False] and info["diverged"][1]
            assert info["termination"][1] == "non_finite" and info["_termination"].tolist() == [False, True, False]
            np.testing.assert_array_equal(o[1], prev[1])
            assert r[1] == 0.0
        elif k == 4:  # NEXT_STEP autoreset of env 1: its first observation again
            assert not te.any() and "termination" not in info
            np.testing.assert_array_equal(o[1], first_obs)
            assert info["t"].tolist() == [0.05, 0.0, 0.05]
        else:
            assert not te.any()


# ------------------------------------------------------- (2) batched = N single baselines
@pytest.mark.parametrize(
    "policy,scenario",
    [("usv/asofntsmc", "usv_train"), ("usv/asontsmc", "usv_train"), ("usv/nftsmc39", "usv_train"),
     ("usv/asofntsmc", "usv_triangle3")],
)
def test_batched_baseline_equals_single_baselines(policy, scenario):
    N, steps, kw = 3, 50, dict(scenario=scenario, duration=0.2)
    venv = _vec(N, **kw)
    rec = run_batched(venv, agents.make_policy(policy, venv), steps, seed=7)
    assert rec["truncated"].sum(axis=0).min() >= 2  # the policy's reset(indices) was exercised
    for j in range(N):
        env = gym.make(ID, **kw)
        pol = agents.make_policy(policy, env)
        obs, _ = env.reset(seed=7 + j)
        pol.reset()
        acts, obss, rews, done = [], [obs], [], False
        for _ in range(steps):
            a = pol.act(obs)  # on the final observation too: its action is ignored, as in the batch
            acts.append(a)
            if done:
                obs, _ = env.reset()
                pol.reset()
                r, done = 0.0, False
            else:
                obs, r, te, tr, _ = env.step(a)
                done = te or tr
            obss.append(obs)
            rews.append(r)
        np.testing.assert_allclose(rec["actions"][:, j], np.array(acts), **TOL)
        # the recorded observations are untouched by the policy's reset(indices)
        np.testing.assert_allclose(rec["obs"][:, j], np.array(obss), **TOL)
        np.testing.assert_allclose(rec["rewards"][:, j], np.array(rews), **TOL)


def test_shared_time_and_per_env_time_paths_agree():
    """One float time while the envs are in step, (N,) times otherwise: the same numbers."""
    kw = dict(scenario="usv_train", duration=0.1)
    actions = _actions(HI, 25, 3, 0.5, 1)
    a, b = _vec(3, **kw), _vec(3, **kw)
    b.unwrapped.share_time = False
    A, B = _run_vector(a, actions, 5), _run_vector(b, actions, 5)
    for k in ("obs", "rew"):
        np.testing.assert_allclose(np.array(A[k]), np.array(B[k]), **TOL)
    np.testing.assert_allclose(np.array([i["acceleration"] for i in A["info"]]),
                               np.array([i["acceleration"] for i in B["info"]]), **TOL)


def test_batched_policy_reset_selected_indices_leaves_the_others():
    venv = _vec(3, scenario="usv_train")
    pol = agents.make_policy("usv/asofntsmc", venv)
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        obs, *_ = venv.step(pol.act(obs))
    keep = obs.copy()
    pol.act(obs)
    before = [np.array(c) for p in pol.policies for c in p.state]
    pol.reset(np.array([1]))
    after = [c for p in pol.policies for c in p.state]
    init = [v for p in pol.policies for v in p.initial_state()]
    assert all(c[1] == v for c, v in zip(after, init))
    assert all(c[0] == b[0] and c[2] == b[2] for c, b in zip(after, before))
    np.testing.assert_array_equal(obs, keep)  # the caller's observation is not written


# ------------------------------------------------------------------------ (3) bad actions
def test_bad_actions_raise_and_out_of_box_actions_are_clipped():
    venv = _vec(2)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((2, 6)))
    venv.reset(seed=0)
    for bad in (np.zeros((3, 6)), np.zeros((2, 3)), np.zeros(12), [[0.0] * 6, [np.nan] + [0.0] * 5],
                np.full((2, 6), np.inf), np.zeros((2, 6), dtype=bool), np.array([["a"] * 6] * 2)):
        with pytest.raises(InvalidActionError, match="USVFormation"):
            venv.step(bad)
    assert issubclass(InvalidActionError, ValueError)
    a = np.tile([1e5, -1e5, 5e3, -5e3, 0.0, 1e9], (2, 1))
    v1, v2 = _vec(2), _vec(2)
    v1.reset(seed=3)
    v2.reset(seed=3)
    o1, r1, _, _, i1 = v1.step(a)
    o2, r2, _, _, i2 = v2.step(np.clip(a, -HI, HI))
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(i1["control"], np.clip(a, -HI, HI))


# ----------------------------------------------------------- (4) Gymnasium vector checks
def _equal(a, b, path=""):
    """Same structure, keys, shapes and dtypes as SyncVectorEnv's; floats to 1e-12."""
    if isinstance(b, dict):
        assert isinstance(a, dict) and set(a) == set(b), (path, set(a) ^ set(b))
        for k in b:
            _equal(a[k], b[k], f"{path}/{k}")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (path, a.shape, b.shape, a.dtype, b.dtype)
    if a.dtype.kind == "f":
        np.testing.assert_allclose(a, b, err_msg=path, **TOL)
    else:
        np.testing.assert_array_equal(a, b, err_msg=path)


def test_spaces_metadata_and_infos_match_gymnasium_sync_vector_env():
    N, kw = 3, dict(scenario=usv_edge_scenario())
    venv, sync = _vec(N, **kw), gym.make_vec(ID, num_envs=N, vectorization_mode="sync", **kw)
    assert isinstance(venv.unwrapped, USVFormationVectorEnv)
    single = gym.make(ID, **kw)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == batch_space(single.observation_space, N)
    assert venv.action_space == batch_space(single.action_space, N)
    venv.action_space.seed(0)
    ov, iv = venv.reset(seed=4)
    os_, is_ = sync.reset(seed=4)
    assert venv.observation_space.contains(ov)
    np.testing.assert_allclose(ov, os_, **TOL)
    _equal(iv, is_)
    saw_termination = False
    for k in range(45):
        a = venv.action_space.sample() if k % 2 else np.tile(HI * [1, 0, 0, 1, 0, 0], (N, 1))
        rv, rs = venv.step(a), sync.step(a)
        assert venv.observation_space.contains(rv[0])
        assert rv[1].dtype == np.float64 and rv[2].dtype == rv[3].dtype == np.bool_
        for x, y in zip(rv[:4], rs[:4]):
            np.testing.assert_allclose(x, y, **TOL)
        _equal(rv[4], rs[4])
        saw_termination |= "termination" in rs[4]
    assert saw_termination
    # a masked reset (Gymnasium 1.x options["reset_mask"]) resets only those envs
    mask = np.array([False, True, False])
    ov, iv = venv.reset(seed=[None, 9, None], options={"reset_mask": mask.copy()})
    os_, is_ = sync.reset(seed=[None, 9, None], options={"reset_mask": mask.copy()})
    np.testing.assert_allclose(ov, os_, **TOL)
    assert iv["_state"].tolist() == is_["_state"].tolist() == mask.tolist()
    np.testing.assert_allclose(iv["state"][1], is_["state"][1], **TOL)
    for _ in range(3):
        a = venv.action_space.sample()
        for x, y in zip(venv.step(a)[:4], sync.step(a)[:4]):
            np.testing.assert_allclose(x, y, **TOL)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(N, dtype=bool)})
    # reset() without a seed continues every env's own random stream, as the single envs do
    ov, iv = venv.reset()
    os_, is_ = sync.reset()
    np.testing.assert_allclose(ov, os_, **TOL)
    _equal(iv, is_)
    venv.close()
    sync.close()


def test_seeding_is_per_env_and_reproducible():
    a = _vec(4, scenario="usv_train")
    b = _vec(4, scenario="usv_train")
    oa, _ = a.reset(seed=21)
    ob, _ = b.reset(seed=[21, 22, 23, 24])
    np.testing.assert_array_equal(oa, ob)
    assert len({tuple(r) for r in oa.round(12).tolist()}) == 4
    oc, _ = b.reset(seed=22)
    np.testing.assert_array_equal(oc[:3], oa[1:])
    with pytest.raises(ValueError, match="seeds"):
        a.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="num_envs"):
        USVFormationVectorEnv(num_envs=0)
