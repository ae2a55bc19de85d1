"""Gymnasium 1.x autoreset modes of the native vector envs (smc_gym.envs.step.BatchStep).

The reference is Gymnasium's own ``SyncVectorEnv`` over ``gym.make`` single envs of the same
id (env i seeded ``seed + i``, reset on done without a seed: what SB3's DummyVecEnv does too),
in the same autoreset mode; and SB3's ``DummyVecEnv`` for ``train.vec_env.SB3VecEnv``.
Episodes end at different steps in every case: env 0 is driven at full actuation (it ends
early by termination or divergence), env 1 at half, env 2 with small random actions (it is
truncated at the short ``duration``).
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from helpers import usv_edge_scenario as _edge_scenario

import smc_gym  # noqa: F401

try:
    from tests.test_env_contract import _available
    from tests.test_usv_vector import _equal
except ImportError:  # pragma: no cover
    from test_env_contract import _available
    from test_usv_vector import _equal

SAME, NEXT, OFF = AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED
TOL = dict(rtol=1e-12, atol=1e-12)
USV = "smc_gym/USVFormation-v0"
#: id -> (kwargs, steps); durations short enough for several episodes of unequal length
CASES = {
    "smc_gym/CartPole-v0": (dict(scenario="cartpole_paper_case2_train", duration=0.3), 150),
    "smc_gym/QTRAttitude-v0": (dict(scenario="qtr_random_steps", dt=0.005, duration=0.6), 400),
    "smc_gym/QuanserHover3DOF-v0": (dict(scenario="hover_train", dt=0.005, duration=0.45), 350),
    USV: (dict(scenario=_edge_scenario()), 120),
}
IDS = [i for i in CASES if _available(i)]
N = 3


def _vec(env_id, mode=None, n=N, **kw):
    if mode is not None:
        kw["autoreset_mode"] = mode
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)


def _sync(env_id, mode, n=N, **kw):
    return SyncVectorEnv([lambda: gym.make(env_id, **kw) for _ in range(n)], autoreset_mode=mode)


def _actions(space, steps, seed=0):
    hi = space.high
    rng = np.random.default_rng(seed)
    a = rng.uniform(-hi, hi, size=(steps, N, hi.shape[0])) * 0.1
    a[:, 0] = hi
    a[:, 1] = 0.5 * hi
    return a


def _close(a, b, what):
    np.testing.assert_allclose(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), err_msg=what, **TOL)


def _assert_same_step_infos(iv, is_, usv):
    """The vector infos equal SyncVectorEnv's: every key for the USV (whose infos have
    Gymnasium's layout), ``t`` / ``state`` / ``diverged`` for the plant envs (unmasked arrays)."""
    fo_v, fo_s = iv.get("final_obs"), is_.get("final_obs")
    assert (fo_v is None) == (fo_s is None)
    if fo_s is not None:
        assert fo_v.dtype == object and fo_v.shape == (N,)
        np.testing.assert_array_equal(iv["_final_obs"], is_["_final_obs"])
        for j in range(N):
            assert (fo_v[j] is None) == (fo_s[j] is None)
            if fo_s[j] is not None:
                _close(fo_v[j], fo_s[j], "final_obs")
    rest_v = {k: v for k, v in iv.items() if k not in ("final_obs", "_final_obs")}
    rest_s = {k: v for k, v in is_.items() if k not in ("final_obs", "_final_obs")}
    if usv:
        _equal(rest_v, rest_s)
        return
    for k in ("t", "state", "diverged"):
        _close(iv[k], is_[k], k)
    if "final_info" in is_:
        np.testing.assert_array_equal(iv["_final_info"], is_["_final_info"])
        fv, fs = iv["final_info"], is_["final_info"]
        for k in ("t", "state", "reference", "control", "diverged"):
            np.testing.assert_array_equal(fv[f"_{k}"], fs[f"_{k}"])
            m = fs[f"_{k}"]
            _close(fv[k][m], fs[k][m], f"final_info/{k}")


def _step_both(venv, sync, a, usv):
    rv, rs = venv.step(a), sync.step(a)
    for x, y, what in zip(rv[:4], rs[:4], ("obs", "reward", "terminated", "truncated")):
        assert np.asarray(x).dtype == np.asarray(y).dtype, what
        _close(x, y, what)
    return rv, rs


# -------------------------------------------------------------- the mode and its kwarg
@pytest.mark.parametrize("env_id", IDS)
def test_autoreset_mode_kwarg_metadata_and_errors(env_id):
    kw = CASES[env_id][0]
    cls_meta = dict(type(_vec(env_id, **kw).unwrapped).metadata)
    assert _vec(env_id, **kw).metadata["autoreset_mode"] is NEXT  # the default
    for given, mode in ((SAME, SAME), ("SameStep", SAME), ("Disabled", OFF), ("NextStep", NEXT)):
        venv = _vec(env_id, given, **kw)
        assert venv.metadata["autoreset_mode"] is mode and venv.unwrapped.autoreset_mode is mode
        assert venv.metadata is not type(venv.unwrapped).metadata
        assert venv.spec.kwargs["autoreset_mode"] == given  # gym.make_vec(venv.spec) rebuilds it
        clone = pickle.loads(pickle.dumps(venv.unwrapped))
        assert clone.metadata["autoreset_mode"] is mode
    assert type(venv.unwrapped).metadata == cls_meta  # the class dict is never mutated
    for bad in ("same_step", "SAME_STEP", 1, None):
        with pytest.raises(ValueError, match="autoreset_mode must be .*'NextStep', 'SameStep', 'Disabled'"):
            _vec(env_id, autoreset_mode=bad, **kw)
    # Gymnasium itself refuses vector_kwargs with vectorization_mode="vector_entry_point"
    with pytest.raises(gym.error.Error, match="vector_kwargs"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point",
                     vector_kwargs={"autoreset_mode": SAME}, **kw)


# ------------------------------------------------------ SAME_STEP equals N single envs
@pytest.mark.parametrize("env_id", IDS)
def test_same_step_equals_single_envs(env_id):
    kw, steps = CASES[env_id]
    usv = env_id == USV
    venv, sync = _vec(env_id, SAME, **kw), _sync(env_id, SAME, **kw)
    ov, iv = venv.reset(seed=21)
    os_, is_ = sync.reset(seed=21)
    _close(ov, os_, "reset obs")
    _assert_same_step_infos(iv, is_, usv)
    ends = np.zeros((steps, N), dtype=bool)
    for k, a in enumerate(_actions(venv.single_action_space, steps)):
        (ov, _, te, tr, iv), (_, _, _, _, is_) = _step_both(venv, sync, a, usv)
        _assert_same_step_infos(iv, is_, usv)
        ends[k] = te | tr
        if ends[k].any():
            assert iv["_final_obs"].tolist() == ends[k].tolist()
            assert not venv.unwrapped._done.any()  # reset inside the step
            for j in np.flatnonzero(ends[k]):
                assert iv["t"][j] == 0.0  # the top-level info is the new episode's
                assert not np.array_equal(iv["final_obs"][j], ov[j])
    first = [np.flatnonzero(ends[:, j]) for j in range(N)]
    assert min(len(f) for f in first) >= 2  # several episodes per env
    assert len({int(f[0]) for f in first}) > 1  # ending at different steps
    assert ends.any(axis=1).sum() > ends.all(axis=1).sum()  # some steps end only some envs


def test_same_step_final_info_of_diverged_envs_has_gymnasium_layout():
    """USV: a divergence's ``termination`` reason is in final_info (masked), not at the top."""
    kw = CASES[USV][0]
    venv, sync = _vec(USV, SAME, **kw), _sync(USV, SAME, **kw)
    venv.reset(seed=2)
    sync.reset(seed=2)
    seen = 0
    for a in _actions(venv.single_action_space, 120, seed=3):
        (_, _, te, _, iv), _ = _step_both(venv, sync, a, usv=True)
        if te.any():
            fi = iv["final_info"]
            assert fi["_termination"].tolist() == te.tolist() and "termination" not in iv
            assert set(fi["termination"][te]) == {"state_bounds"}
            assert all(v is None for v in fi["termination"][~te])
            assert fi["agents"]["_usv_1"].tolist() == te.tolist()
            seen += 1
    assert seen >= 2


# ------------------------------------------------------------------ NEXT_STEP unchanged
@pytest.mark.parametrize("env_id", IDS)
def test_next_step_and_reset_mask_match_sync_vector_env(env_id):
    """NEXT_STEP (and SAME_STEP) with a masked reset mid-run: as SyncVectorEnv."""
    kw, steps = CASES[env_id]
    for mode in (NEXT, SAME):
        venv, sync = _vec(env_id, mode, **kw), _sync(env_id, mode, **kw)
        _close(venv.reset(seed=4)[0], sync.reset(seed=4)[0], "reset")
        acts = _actions(venv.single_action_space, steps, seed=1)
        for k, a in enumerate(acts):
            if k in (steps // 3, 2 * steps // 3):
                mask = np.array([False, True, k % 2 == 0])
                seed = None if k == steps // 3 else [None, 90 + k, None]
                ov, iv = venv.reset(seed=seed, options={"reset_mask": mask.copy()})
                os_, is_ = sync.reset(seed=seed, options={"reset_mask": mask.copy()})
                _close(ov, os_, f"masked reset at {k}")
                _close(iv["state"][mask], is_["state"][mask], "masked reset state")
            _step_both(venv, sync, a, env_id == USV)


# ---------------------------------------------------------------- DISABLED: frozen envs
def _internals(venv, j):
    """What must not move while env j is frozen (its state is checked through info["state"])."""
    u = venv.unwrapped
    noise = getattr(u, "_noise_idx", None)
    return (int(u._k[j]), str(u._rngs[j].bit_generator.state), None if noise is None else int(noise[j]))


@pytest.mark.parametrize("env_id", IDS)
def test_disabled_freezes_ended_envs_until_a_masked_reset(env_id):
    kw, steps = CASES[env_id]
    venv, sync = _vec(env_id, OFF, **kw), _sync(env_id, OFF, **kw)
    acts = _actions(venv.single_action_space, steps, seed=2)
    _close(venv.reset(seed=8)[0], sync.reset(seed=8)[0], "reset")
    ended = np.zeros(N, dtype=bool)
    last = {}
    frozen_steps = np.zeros(N, dtype=int)
    resets = checked = 0
    frozen_at = {}
    for a in acts:
        ov, rv, tv, trv, iv = venv.step(a)
        if ended.any():  # frozen envs: what they returned when they ended, nothing changes
            for j in np.flatnonzero(ended):
                o, te, tr, t, x = last[j]
                np.testing.assert_array_equal(ov[j], o)
                assert rv[j] == 0.0 and tv[j] == te and trv[j] == tr
                assert iv["t"][j] == t and np.array_equal(iv["state"][j], x)
                assert not iv["diverged"][j] and not np.any(iv["control"][j])
                assert _internals(venv, j) == frozen_at[j]  # step counter, random stream, noise index
                frozen_steps[j] += 1
                checked += 1
        live = ~ended
        # the live envs step as the single envs do (SyncVectorEnv needs every env live: step
        # its envs one by one)
        for j in np.flatnonzero(live):
            o, r, te, tr, info = sync.envs[j].step(a[j])
            _close(ov[j], o, "obs")
            _close(rv[j], r, "reward")
            assert (tv[j], trv[j]) == (te, tr)
            _close(iv["t"][j], info["t"], "t")
            _close(iv["state"][j], info["state"], "state")
            if te or tr:
                ended[j] = True
                last[j] = (ov[j].copy(), bool(te), bool(tr), iv["t"][j], iv["state"][j].copy())
                frozen_at[j] = _internals(venv, j)
        # keep some ended envs frozen for a while, then reset them (env 1 with a seed)
        due = ended & (frozen_steps >= 5)
        if due.any():
            seed = 500 if due[1] and resets % 2 else None
            ov2, iv2 = venv.reset(seed=seed, options={"reset_mask": due.copy()})
            for j in range(N):
                if due[j]:
                    o, info = sync.envs[j].reset(seed=None if seed is None else seed + j)
                    _close(ov2[j], o, "masked reset obs")
                    _close(iv2["state"][j], info["state"], "masked reset state")
                else:
                    np.testing.assert_array_equal(ov2[j], ov[j])  # untouched
            ended &= ~due
            frozen_steps[due] = 0
            resets += 1
    assert resets >= 3 and checked >= 20
    # an all-frozen batch stays frozen; a full reset() restarts every env
    while not ended.all():
        _, _, te, tr, _ = venv.step(acts[0])
        ended |= te | tr
    o1 = venv.step(acts[0])[0]
    np.testing.assert_array_equal(venv.step(acts[1])[0], o1)
    _close(venv.reset(seed=3)[0], sync.reset(seed=3)[0], "full reset")
    with pytest.raises(ValueError, match="finite"):  # a frozen env's action is still validated
        bad = acts[0].copy()
        bad[0, 0] = np.nan
        venv.step(bad)


@pytest.mark.parametrize("env_id", IDS)
def test_full_reset_with_a_list_of_seeds(env_id):
    """A list seeds env i with seed[i]; None continues env i's own stream (SyncVectorEnv's rule)."""
    kw = CASES[env_id][0]
    venv, sync = _vec(env_id, SAME, **kw), _sync(env_id, SAME, **kw)
    _close(venv.reset(seed=[3, 4, 5])[0], sync.reset(seed=[3, 4, 5])[0], "list")
    a = _actions(venv.single_action_space, 4)
    for k in range(4):
        _step_both(venv, sync, a[k], env_id == USV)
    ov, iv = venv.reset(seed=[None, 40, None])
    os_, is_ = sync.reset(seed=[None, 40, None])
    _close(ov, os_, "list with None")
    _close(iv["state"], is_["state"], "state")
    with pytest.raises(ValueError, match="seeds"):
        venv.reset(seed=[1, 2])


@pytest.mark.parametrize("env_id", IDS)
def test_reset_mask_is_validated(env_id):
    venv = _vec(env_id, OFF, **CASES[env_id][0])
    with pytest.raises(gym.error.ResetNeeded):
        venv.reset(options={"reset_mask": np.ones(N, dtype=bool)})
    venv.reset(seed=0)
    for bad in (np.zeros(N, dtype=bool), np.ones(N + 1, dtype=bool), np.ones(N, dtype=int)):
        with pytest.raises(ValueError, match="reset_mask"):
            venv.reset(options={"reset_mask": bad})
    with pytest.raises(ValueError, match="seeds"):
        venv.reset(seed=[1, 2], options={"reset_mask": np.ones(N, dtype=bool)})


# ------------------------------------------------------------------------ SB3 adapter
@pytest.mark.parametrize("env_id", ["smc_gym/CartPole-v0", USV])
def test_sb3_vecenv_over_same_step_equals_dummy_vec_env(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.vec_env import SB3VecEnv

    kw, steps = CASES[env_id]
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(_vec(env_id, **kw))  # NEXT_STEP (the default) is refused
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(_vec(env_id, OFF, **kw))
    ours = SB3VecEnv(_vec(env_id, SAME, **kw))
    ref = DummyVecEnv([lambda: gym.make(env_id, **kw) for _ in range(N)])
    ours.seed(13)
    ref.seed(13)
    np.testing.assert_allclose(ours.reset(), ref.reset(), **TOL)
    n_done = np.zeros(N, dtype=int)
    for a in _actions(ours.action_space, steps, seed=5):
        oa, ra, da, ia = ours.step(a)
        ob, rb, db, ib = ref.step(a)
        np.testing.assert_allclose(oa, ob, **TOL)
        np.testing.assert_allclose(ra, rb, **TOL)
        np.testing.assert_array_equal(da, db)
        for x, y in zip(ia, ib):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert ("terminal_observation" in x) == ("terminal_observation" in y)
            if "terminal_observation" in y:
                np.testing.assert_allclose(x["terminal_observation"], y["terminal_observation"], **TOL)
            np.testing.assert_allclose(x["t"], y["t"], **TOL)
            np.testing.assert_allclose(x["state"], y["state"], **TOL)
        for x, y in zip(ours.reset_infos, ref.reset_infos):
            np.testing.assert_allclose(x["state"], y["state"], **TOL)
        n_done += da
    assert n_done.min() >= 2 and len(set(n_done.tolist())) > 1
