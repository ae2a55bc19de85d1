"""Batched residual ids: ``gym.make_vec(residual_id, ..., vectorization_mode="vector_entry_point")``
equals N single residual envs transition for transition (autoresets, episodes ending at
different control steps within an agent period, masked resets), a zero residual equals the
batched base on the plain vector env, and SB3 trains on it."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import agents
import smc_gym
from smc_gym.envs.step import BatchStep
from smc_gym.errors import InvalidActionError
from smc_gym.wrappers import ResidualVectorSMC
from smc_gym.wrappers import residual_vector as rv

TOL = dict(rtol=1e-12, atol=1e-12)
MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)

# per id: kwargs making episodes end at different control steps (a saturating residual makes
# env 0 fall or diverge; durations that are no multiple of the period truncate mid-period),
# agent steps, envs, and masked resets {agent step: envs reset before it}
CASES = {
    "smc_gym/CartPoleResidual-v0": (
        dict(scale=50.0, agent_period=3, duration=0.5, scenario="cartpole_paper_case1_train"), 40, 4, {}),
    "smc_gym/QTRAttitudeResidual-v0": (dict(scale=1000.0, duration=0.955, scenario="qtr_train"), 120, 3, {}),
    "smc_gym/QuanserHover3DOFResidual-v0": (dict(scale=10.0, duration=0.455, scenario="hover_train"), 60, 3, {}),
    "smc_gym/USVFormationResidual-v0": (
        dict(scale=1e5, agent_period=3, duration=0.25, scenario="usv_train"), 24, 3, {3: [1], 13: [0, 2]}),
}


def _actions(steps: int, n: int, m: int) -> np.ndarray:
    """Env 0 pushes at +1 (falls / diverges first), env 1 random signs, env 2 zero, env 3
    random beyond the Box (clipped to [-1, 1])."""
    rng = np.random.default_rng(7)
    a = np.zeros((steps, n, m), dtype=np.float32)
    a[:, 0] = 1.0
    if n > 1:
        a[:, 1] = np.sign(rng.normal(size=(steps, m)))
    if n > 3:
        a[:, 3] = 2.0 * rng.normal(size=(steps, m))
    return a


def _singles(rid, kw, n, seed, actions, mode, resets):
    """N single residual envs (env i seeded seed + i, reset without a seed after an end) under
    ``mode``'s semantics, recorded per agent step."""
    envs = [gym.make(rid, **kw) for _ in range(n)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    done, flags = [False] * n, [(False, False)] * n
    rec = []
    for t, a in enumerate(actions):
        for i in resets.get(t, []):
            obs[i], done[i] = envs[i].reset()[0], False
        step = {"obs": [], "rew": [], "te": [], "tr": [], "final": [None] * n, "info": [None] * n}
        for i, e in enumerate(envs):
            if done[i] and mode is AutoresetMode.NEXT_STEP:
                obs[i], info = e.reset()
                r, te, tr, done[i] = 0.0, False, False, False
                step["info"][i] = info
            elif done[i]:  # DISABLED: frozen
                r, (te, tr) = 0.0, flags[i]
            else:
                obs[i], r, te, tr, info = e.step(a[i])
                step["info"][i] = info
                if te or tr:
                    if mode is AutoresetMode.SAME_STEP:
                        step["final"][i] = (obs[i], info)
                        obs[i], info = e.reset()
                        step["info"][i] = info
                    else:
                        done[i], flags[i] = True, (te, tr)
            for k, v in (("obs", obs[i]), ("rew", r), ("te", te), ("tr", tr)):
                step[k].append(v)
        rec.append(step)
    return rec


def _vector_run(rid, kw, n, seed, actions, mode, resets):
    venv = gym.make_vec(rid, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    assert isinstance(venv, ResidualVectorSMC) and venv.metadata["autoreset_mode"] is mode
    venv.reset(seed=seed)
    rec = []
    for t, a in enumerate(actions):
        if t in resets:
            mask = np.zeros(n, dtype=bool)
            mask[resets[t]] = True
            venv.reset(options={"reset_mask": mask})
        rec.append(venv.step(a))
    return venv, rec


def _same_infos(info, singles, t):
    """The vector info's rows equal the single envs' infos (None: not compared) on the keys both
    lay out alike (a reset info has no base_action: its mask is off)."""
    for key in ("t", "state", "control", "diverged", "base_action"):
        for i, s in enumerate(singles):
            if s is None:
                continue
            has = key in info and bool(info.get(f"_{key}", np.ones(len(singles), bool))[i])
            assert has == (key in s), (t, i, key)
            if has:
                np.testing.assert_allclose(info[key][i], s[key], **TOL, err_msg=f"info[{key!r}], agent step {t}, env {i}")


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("rid", list(CASES))
def test_vector_residual_equals_single_residual_envs(rid, mode):
    kw, steps, n, resets = CASES[rid]
    m = gym.make(rid, **kw).action_space.shape[0]
    actions = _actions(steps, n, m)
    ref = _singles(rid, kw, n, 5, actions, mode, resets)
    venv, vec = _vector_run(rid, kw, n, 5, actions, mode, resets)
    ends = []
    for t, ((obs, rew, te, tr, info), s) in enumerate(zip(vec, ref)):
        np.testing.assert_allclose(obs, np.array(s["obs"]), **TOL, err_msg=f"obs, agent step {t}")
        np.testing.assert_allclose(rew, np.array(s["rew"]), **TOL, err_msg=f"reward, agent step {t}")
        assert te.tolist() == s["te"] and tr.tolist() == s["tr"], t
        _same_infos(info, s["info"], t)
        finals = [i for i in range(n) if s["final"][i] is not None]
        if mode is AutoresetMode.SAME_STEP:
            assert info.get("_final_obs", np.zeros(n, bool)).tolist() == [i in finals for i in range(n)], t
            for i in finals:
                np.testing.assert_allclose(info["final_obs"][i], s["final"][i][0], **TOL)
                _same_infos(info["final_info"], [s["final"][i][1] if j == i else None for j in range(n)], t)
        ends += [(t, i) for i in range(n) if s["te"][i] or s["tr"][i]]
    # the case is what it claims: episodes end, at different agent steps
    assert ends and len({t for t, _ in ends}) > 1, ends
    if mode is AutoresetMode.DISABLED:  # the frozen envs can be reset and run on
        done = vec[-1][2] | vec[-1][3]
        if done.any():
            venv.reset(options={"reset_mask": done})
            obs, r, *_ = venv.step(np.zeros((n, m), dtype=np.float32))
            assert np.isfinite(obs).all() and (r[done] != 0).all()


def test_episodes_end_within_the_agent_period():
    """The cart-pole case ends episodes at sub-steps 0, 1 and 2 of the 3-step period (the
    single wrapper breaks out there), so the batched run exercises each."""
    kw, steps, n, _ = CASES["smc_gym/CartPoleResidual-v0"]
    actions = _actions(steps, n, 1)
    env = gym.make("smc_gym/CartPoleResidual-v0", **kw)
    env.reset(seed=5)
    phases = set()
    for a in actions[:, 0]:
        _, _, te, tr, info = env.step(a)
        if te or tr:
            phases.add(round(info["t"] / 0.01) % 3)
            env.reset()
    assert len(phases) >= 2, phases


@pytest.mark.parametrize("rid", list(CASES))
def test_zero_residual_is_the_batched_base(rid):
    """Zero residual: the agent observation (plain part, base action), rewards and flags are the
    batched base policy's run on the plain vector env, bitwise (with autoresets at period 1)."""
    base_id, base, _scale, period = smc_gym.RESIDUAL_ENVS[rid]
    n, kw = 3, dict(duration=0.3 if period == 1 else 0.05)
    venv = gym.make_vec(rid, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    plain = gym.make_vec(base_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    pol = agents.make_policy(base, plain)
    o_res, _ = venv.reset(seed=2)
    o, _ = plain.reset(seed=2)
    pol.reset()
    u = pol.act(o)
    d, zero = o.shape[1], np.zeros((n, venv.single_action_space.shape[0]), np.float32)
    done, ends = np.zeros(n, dtype=bool), 0
    for _ in range(40 if period == 1 else 4):
        np.testing.assert_array_equal(o_res[:, :d], o)
        np.testing.assert_array_equal(o_res[:, d:], u / plain.single_action_space.high)
        o_res, r_res, te_res, tr_res, _ = venv.step(zero)
        total = np.zeros(n)
        for _ in range(period):  # as smc_gym.rollout.run_batched
            o, r, te, tr, _ = plain.step(u)
            if done.any():
                pol.reset(np.flatnonzero(done))
            done = te | tr
            total = total + r
            u = pol.act(o)
        np.testing.assert_array_equal(r_res, total)
        assert te_res.tolist() == te.tolist() and tr_res.tolist() == tr.tolist()
        ends += int(done.sum())
    assert ends > 0 or period > 1


ALGO_KW = {  # a few thousand agent steps each, small batches: a smoke test of learning, not of quality
    "ppo": dict(n_steps=128, batch_size=256, n_epochs=2),
    "sac": dict(learning_starts=512, batch_size=64, train_freq=1, gradient_steps=1, buffer_size=4096),
    "td3": dict(learning_starts=512, batch_size=64, train_freq=1, gradient_steps=1, buffer_size=4096),
}


@pytest.mark.parametrize("algo", list(ALGO_KW))
@pytest.mark.parametrize("env_id", list(CASES))
def test_sb3_learns_on_every_batched_residual_env(env_id, algo):
    """PPO, SAC and TD3 train a few thousand agent steps through SB3VecEnv on every batched
    residual id (episodes end and autoreset inside, short durations), and the weights move."""
    import stable_baselines3 as sb3
    import torch

    from train.vec_env import SB3VecEnv

    torch.set_num_threads(1)
    n, steps = (8, 2048) if algo == "ppo" else (16, 2048)  # off-policy: one gradient step per 16 agent steps
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, duration=0.3)
    from stable_baselines3.common.vec_env import VecMonitor

    env = VecMonitor(SB3VecEnv(venv))
    model = getattr(sb3, algo.upper())("MlpPolicy", env, seed=0, device="cpu", **ALGO_KW[algo])
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(steps)
    assert model.num_timesteps >= steps
    after = list(model.policy.parameters())
    assert all(torch.isfinite(p).all() for p in after)
    assert any(not torch.equal(a, b) for a, b in zip(before, after)), "no weight moved"
    assert model.ep_info_buffer is not None and len(model.ep_info_buffer) > 0  # episodes ended and were logged
    obs = env.reset()
    a, _ = model.predict(obs, deterministic=True)
    obs, r, dones, infos = env.step(a)
    assert obs.shape == (n, *venv.single_observation_space.shape) and np.isfinite(r).all() and len(infos) == n


# ----------------------------------------------------------------------------- own logic
def _vec(**kw):
    return gym.make_vec("smc_gym/CartPoleResidual-v0", num_envs=3, vectorization_mode="vector_entry_point", **kw)


def test_spaces_kwargs_and_metadata_are_the_single_ids():
    for rid in smc_gym.RESIDUAL_ENVS:
        single = gym.make(rid, duration=0.1)
        venv = gym.make_vec(rid, num_envs=2, vectorization_mode="vector_entry_point", duration=0.1)
        assert venv.single_observation_space == single.observation_space
        assert venv.single_action_space == single.action_space
        assert venv.observation_space.shape == (2, *single.observation_space.shape)
        assert venv.agent_period == single.agent_period and (venv.scale == single.scale).all()
    venv = _vec(base="cartpole/tsmc", scale=1.5, agent_period=2, base_action_in_obs=False, scenario="cartpole_paper_case2",
                autoreset_mode="SameStep")
    assert type(venv.base_policy.policy).__name__ == "TSMC" and venv.base_policy.policy.num_envs == 3
    assert venv.scale.tolist() == [1.5] and venv.agent_period == 2 and venv.single_observation_space.shape == (7,)
    assert venv.env.scenario.name == "cartpole_paper_case2"
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert _vec().metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # per instance, not the class's
    assert ResidualVectorSMC.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    _, info = venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.zeros((3, 1), np.float32))
    np.testing.assert_allclose(info["t"], 0.02)
    assert info["base_action"].shape == (3, 1)


def test_bad_inputs_raise_clear_errors():
    venv = _vec()
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((3, 1), np.float32))
    venv.reset(seed=0)
    for bad in (np.zeros((2, 1)), np.zeros(3), np.array([[0.0], [np.nan], [0.0]]), np.array([["a"], ["b"], ["c"]])):
        with pytest.raises(InvalidActionError, match="residual action"):
            venv.step(bad)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    with pytest.raises(ValueError, match="autoreset_mode"):
        _vec(autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="scale"):
        _vec(scale=-1.0)
    with pytest.raises(ValueError, match="agent_period"):
        _vec(agent_period=0)
    plain = gym.make_vec("smc_gym/CartPole-v0", num_envs=2, vectorization_mode="vector_entry_point")
    pol = agents.make_policy("cartpole/ftsmc_sta", plain)
    with pytest.raises(ValueError, match="DISABLED"):
        ResidualVectorSMC(plain, pol)
    frozen = gym.make_vec("smc_gym/CartPole-v0", num_envs=2, vectorization_mode="vector_entry_point",
                          autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(TypeError, match="act_rows"):
        ResidualVectorSMC(frozen, pol)


def test_row_policy_advances_only_the_rows():
    """act_rows: the rows' states advance as act's; the others keep theirs (stacked USV too)."""
    from agents.residual_envs import RowPolicy

    for plain_id, base in (("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso"), ("smc_gym/USVFormation-v0", "usv/asofntsmc")):
        venv = gym.make_vec(plain_id, num_envs=3, vectorization_mode="vector_entry_point")
        obs, _ = venv.reset(seed=0)
        a, b = RowPolicy(agents.make_policy(base, venv)), agents.make_policy(base, venv)
        for _ in range(3):  # the same states in a and b
            a.act(obs), b.act(obs)
            obs, *_ = venv.step(np.zeros(venv.action_space.shape))
        holders_a = [p.state for p in getattr(a.policy, "policies", [a.policy])]
        before = [[np.array(c) for c in s] for s in holders_a]
        rows = np.array([False, True, False])
        u = a.act_rows(obs, rows)
        u_b = b.act(obs)
        np.testing.assert_array_equal(u, u_b)
        for pa, pb, old in zip(getattr(a.policy, "policies", [a.policy]), getattr(b, "policies", [b]), before):
            for ca, cb, co in zip(pa.state, pb.state, old):
                ca, cb, co = np.broadcast_to(ca, (3,)), np.broadcast_to(cb, (3,)), np.broadcast_to(co, (3,))
                assert ca[1] == cb[1] and ca[0] == co[0] and ca[2] == co[2]


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
def test_base_is_reset_for_exactly_the_envs_that_reset(mode):
    kw, steps, n, _ = CASES["smc_gym/CartPoleResidual-v0"]
    venv = _vec_n(n, autoreset_mode=mode, **kw)
    venv.reset(seed=5)
    calls = []
    reset = venv.base_policy.reset
    venv.base_policy.reset = lambda indices=None: calls.append(np.array(indices)) or reset(indices)
    done = np.zeros(n, dtype=bool)
    for a in _actions(steps, n, 1):
        calls.clear()
        if mode is AutoresetMode.DISABLED and done.any():
            venv.reset(options={"reset_mask": done.copy()})
            assert len(calls) == 1 and calls[0].tolist() == done.tolist()
            calls.clear()
        _, _, te, tr, _ = venv.step(a)
        expect = {AutoresetMode.NEXT_STEP: done, AutoresetMode.SAME_STEP: te | tr}.get(mode)
        if expect is not None and expect.any():
            assert len(calls) == 1 and calls[0].tolist() == expect.tolist()
        else:
            assert not calls
        done = te | tr


def _vec_n(n, **kw):
    return gym.make_vec("smc_gym/CartPoleResidual-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


# --------------------------------------------- the infos: merged only where a row changes
class _EveryStepInfos:
    """The rule as the previous implementation computed it: from the first control step an env
    ended at on, the inner info merged in for the envs alive at every control step."""

    def __init__(self, n):
        self.start, self.info = None, {}

    def add(self, step_info, alive, ended):
        if self.start is None:
            self.start = alive.copy()
        same = (alive == self.start).all()
        self.info = step_info if same else BatchStep.merge_infos(self.info, step_info, alive)

    def result(self, alive):
        return self.info


def _assert_same_info(a, b, where=""):
    """Bitwise: the same keys in the same order, dtypes, shapes and values (object arrays by element)."""
    assert list(a) == list(b), where
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, dict):
            _assert_same_info(x, y, f"{where}/{k}")
        elif isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype and x.shape == y.shape, (where, k)
            if x.dtype == object:
                for u, v in zip(x, y):
                    assert (u is None and v is None) or np.array_equal(u, v), (where, k)
            else:
                np.testing.assert_array_equal(x, y, err_msg=f"{where}/{k}")
        else:
            assert type(x) is type(y) and x == y, (where, k)


def _random_info(rng, n, layout):
    """A vector info of one layout (every key, masks all true), or (``layout`` False) of another:
    a key present for some envs only, a nested mask with an env off, an unmasked key masked,
    or another dtype."""
    info = {"t": rng.normal(size=n), "state": rng.normal(size=(n, 2)), "ok": rng.random(n) < 0.5}
    sub = {"x": rng.normal(size=(n, 3)), "_x": np.ones(n, dtype=bool)}
    change = -1 if layout else rng.integers(4)
    if change == 0:
        info["why"] = np.where(rng.random(n) < 0.5, "bounds", None).astype(object)
        info["_why"] = rng.random(n) < 0.5
    elif change == 1:
        sub["_x"] = rng.random(n) < 0.7
    elif change == 2:
        info["_t"] = rng.random(n) < 0.7
    elif change == 3:
        info["state"] = info["state"].astype(np.float32)
    info["agents"], info["_agents"] = {"a1": sub, "_a1": np.ones(n, dtype=bool)}, np.ones(n, dtype=bool)
    return info


def test_last_infos_equal_a_merge_at_every_control_step():
    """Random agent steps: envs end at random control steps, some envs idle from the start,
    the layout changing at random steps (a key or a mask entry missing): the lazily merged
    infos equal the per-control-step merges bit for bit."""
    rng = np.random.default_rng(0)
    n, paths = 6, set()
    for trial in range(400):
        alive = rng.random(n) < 0.85
        fast, slow = rv._LastInfos(n), _EveryStepInfos(n)
        odd = rng.random() < 0.5  # this agent step has control steps of other layouts
        p_end = rng.choice([0.0, 0.03, 0.15])
        for j in range(10):
            if j and not alive.any():
                break
            info = _random_info(rng, n, layout=not (odd and rng.random() < 0.5))
            ended = alive & (rng.random(n) < p_end)
            fast.add(info, alive, ended)
            slow.add(info, alive, ended)
            alive = alive & ~ended
        _assert_same_info(fast.result(alive), slow.result(alive), f"trial {trial}")
        paths.add((fast.info is not None, fast.every_step))
    assert paths == {(False, False), (True, False), (True, True)}, paths  # every path taken


def _usv_edge_scenario():
    """Follower 1 starts 0.2-1 m south of the north state bound heading north: each env leaves
    the bounds (diverges, info "termination" for that env only) after its own number of steps."""
    from smc_gym.scenarios.base import UniformState
    from smc_gym.scenarios.usv import formation_scenario

    x0 = [1e5 - 1.0, 3.0, 0.0, 3.0, 0.0, 0.0, -1.0, -5.0, np.pi, 0.0, 0.0, 0.0]
    hi = list(x0)
    hi[0] = 1e5 - 0.2
    return formation_scenario(
        "usv_edge_test", ((0, 0, 0), (1, 0, 1), (1, 1, 0)), ((-(48**0.5), 4.0, 0.0), (-(48**0.5), -4.0, 0.0)),
        UniformState(tuple(x0), tuple(hi)), duration=1.0, settings={"disturbance_scale": "random"},
    )


# (id, kwargs, envs, agent steps): episodes ending at several control steps of one agent step
# (cart-pole: falls and truncation, one inner layout; USV: divergences, "termination" masked)
LAZY_CASES = {
    "cartpole": ("smc_gym/CartPoleResidual-v0",
                 dict(scale=100.0, agent_period=5, duration=0.53, scenario="cartpole_paper_case1_train"), 8, 60),
    "usv": ("smc_gym/USVFormationResidual-v0", dict(scale=1e5, agent_period=5, scenario="edge"), 4, 20),
}


def _recorded_run(rid, kw, n, steps, mode):
    if kw.get("scenario") == "edge":
        kw = {**kw, "scenario": _usv_edge_scenario()}
    venv = gym.make_vec(rid, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    venv.reset(seed=3)
    rng = np.random.default_rng(1)
    m = venv.single_action_space.shape[0]
    out, done = [], np.zeros(n, dtype=bool)
    for t in range(steps):
        if mode is AutoresetMode.DISABLED and done.any() and t % 4:  # frozen envs every 4th step
            out.append(copy.deepcopy(venv.reset(options={"reset_mask": done})))
        a = (rng.uniform(-1, 1, (n, m)) * np.linspace(0, 1, n)[:, None]).astype(np.float32)
        out.append(copy.deepcopy(venv.step(a)))
        done = out[-1][2] | out[-1][3]
    return out


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("case", list(LAZY_CASES))
def test_infos_equal_the_per_control_step_merges(case, mode, monkeypatch):
    """The whole step's outputs (infos, final_info, reset rows) equal those of the previous
    implementation (:class:`_EveryStepInfos` in place of ``_LastInfos``) bit for bit, on runs
    whose agent steps see envs end at several different control steps."""
    rid, kw, n, steps = LAZY_CASES[case]
    seen = []

    class Spy(rv._LastInfos):
        def add(self, step_info, alive, ended):
            self.ends = getattr(self, "ends", 0) + bool(ended.any())
            super().add(step_info, alive, ended)

        def result(self, alive):
            seen.append((getattr(self, "ends", 0), self.every_step, bool(alive.any())))
            return super().result(alive)

    monkeypatch.setattr(rv, "_LastInfos", Spy)
    lazy = _recorded_run(rid, kw, n, steps, mode)
    monkeypatch.setattr(rv, "_LastInfos", _EveryStepInfos)
    eager = _recorded_run(rid, kw, n, steps, mode)
    assert len(lazy) == len(eager)
    for t, (a, b) in enumerate(zip(lazy, eager)):
        for x, y in zip(a[:-1], b[:-1]):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y, err_msg=f"agent step {t}")
        _assert_same_info(a[-1], b[-1], f"agent step {t}")
    # the runs are what they claim: ends at >= 2 control steps of an agent step, with survivors
    assert any(ends >= 2 and survivors for ends, _, survivors in seen), seen
    if case == "usv":  # divergences: the "termination" key masked to one env, merged every step
        assert any(every for _, every, _ in seen)
    else:  # one inner layout: the lazy merges throughout
        assert not any(every for _, every, _ in seen)
