"""train.vec_env.SB3VecEnv: an SB3 VecEnv over a Gymnasium VectorEnv (SAME_STEP autoreset).

The reference is SB3's DummyVecEnv of the same single envs, seeded the same.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

from train.vec_env import SB3VecEnv, _plain, unpack_info, unpack_infos

SAME = AutoresetMode.SAME_STEP


# --------------------------------------------------------------------------- helpers
def cartpole_fns(n: int = 4):
    return [lambda: gym.make("CartPole-v1", max_episode_steps=20) for _ in range(n)]


def pendulum_fns(n: int = 3):
    # different time limits: the envs' episode boundaries fall on different steps
    return [lambda i=i: gym.make("Pendulum-v1", max_episode_steps=15 + 3 * i) for i in range(n)]


def sample_actions(space: spaces.Space, n: int, rng: np.random.Generator) -> np.ndarray:
    if isinstance(space, spaces.Discrete):
        return rng.integers(0, space.n, size=n)
    return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(space.dtype)


def pair(fns, seed: int = 7):
    """(SB3VecEnv over SyncVectorEnv SAME_STEP, DummyVecEnv) of the same envs, both seeded."""
    ours = SB3VecEnv(SyncVectorEnv(fns, autoreset_mode=SAME))
    ref = DummyVecEnv(fns)
    ours.seed(seed)
    ref.seed(seed)
    return ours, ref


def assert_info_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys(), (a, b)
    for k in a:
        if isinstance(a[k], dict):
            assert_info_equal(a[k], b[k])
        elif isinstance(a[k], np.ndarray) or isinstance(b[k], np.ndarray):
            assert np.asarray(a[k]).dtype == np.asarray(b[k]).dtype, k
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], (k, a[k], b[k])


def run_both(ours, ref, steps: int, seed: int = 0, exclude=("episode",)):
    """Step both with the same random actions; assert equal results; return (dones, truncs)."""
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    oa, ob = ours.reset(), ref.reset()
    assert oa.dtype == ob.dtype
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(seed)
    dones, truncs, terms = [], [], []
    for _ in range(steps):
        act = sample_actions(ours.action_space, ours.num_envs, rng)
        oa, ra, da, ia = ours.step(act)
        ob, rb, db, ib = ref.step(act)
        assert oa.dtype == ob.dtype and ra.dtype == rb.dtype and da.dtype == db.dtype
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        assert len(ia) == len(ib) == ours.num_envs
        for x, y in zip(ia, ib):
            x = {k: v for k, v in x.items() if k not in exclude}
            y = {k: v for k, v in y.items() if k not in exclude}
            assert_info_equal(x, y)
        for x, y in zip(ours.reset_infos, ref.reset_infos):
            assert_info_equal(x, y)
        dones.append(da)
        truncs.append([i["TimeLimit.truncated"] for i in ia])
        terms.append([d and not i["TimeLimit.truncated"] for d, i in zip(da, ia)])
    return np.array(dones), np.array(truncs), np.array(terms)


# ------------------------------------------------------- SyncVectorEnv vs DummyVecEnv
@pytest.mark.parametrize("make_fns", [cartpole_fns, pendulum_fns], ids=["CartPole", "Pendulum"])
def test_matches_dummy_vec_env(make_fns):
    ours, ref = pair(make_fns())
    dones, truncs, terms = run_both(ours, ref, steps=300)
    assert truncs.any()  # time limits hit
    if make_fns is cartpole_fns:
        assert terms.any()  # and real terminations
    # episode boundaries on different steps across the envs
    assert any(0 < d.sum() < d.size for d in dones)
    assert len({tuple(np.flatnonzero(dones[:, i])) for i in range(ours.num_envs)}) > 1
    ours.close()
    ref.close()
    assert ours.vector_env.closed


def test_step_async_wait_and_list_actions():
    ours, ref = pair(cartpole_fns(2), seed=3)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    for t in range(40):
        act = [t % 2, (t // 3) % 2]  # a plain list, as DummyVecEnv also accepts
        ours.step_async(act)
        ref.step_async(act)
        oa, ra, da, _ = ours.step_wait()
        ob, rb, db, _ = ref.step_wait()
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)


def test_async_vector_env_matches_dummy():
    from gymnasium.vector import AsyncVectorEnv

    fns = cartpole_fns(2)
    ours = SB3VecEnv(AsyncVectorEnv(fns, autoreset_mode=SAME))
    ref = DummyVecEnv(fns)
    try:
        ours.seed(21)
        ref.seed(21)
        dones, _, _ = run_both(ours, ref, steps=60)  # step_async / step_wait in the workers
        assert dones.any()
        assert ours.get_attr("gravity", indices=[1]) == [9.8]
        assert not ours.has_attr("marker")
        with pytest.raises(AttributeError):
            ours.get_attr("marker")
        with pytest.raises(ValueError, match="all envs"):
            ours.set_attr("marker", 3, indices=[1])
        ours.set_attr("marker", 2)
        ours.set_attr("marker", 3, indices=[1])
        assert ours.get_attr("marker") == [2, 3]
        with pytest.raises(NotImplementedError, match="subset"):
            ours.env_method("get_wrapper_attr", "gravity", indices=[0])
        assert ours.env_method("get_wrapper_attr", "gravity") == [9.8, 9.8]
    finally:
        ours.close()


def test_seed_gives_env_i_seed_plus_i():
    ours, ref = pair(pendulum_fns(3), seed=0)
    assert ours.seed(123) == ref.seed(123) == [123, 124, 125]
    oa = ours.reset()
    np.testing.assert_array_equal(oa, ref.reset())
    for i in range(3):
        single, _ = gym.make("Pendulum-v1").reset(seed=123 + i)
        np.testing.assert_array_equal(oa[i], single)
    # seeds are used once: the next reset continues each env's own stream, as DummyVecEnv
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    assert ours._seeds == [None, None, None]
    # set_options is passed to the next reset only (same options for every env)
    ours.seed(5)
    ref.seed(5)
    ours.set_options({"x_init": 0.1, "y_init": 0.2})
    ref.set_options({"x_init": 0.1, "y_init": 0.2})
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    ours.set_options([{"x_init": 0.1}, {}, {}])
    with pytest.raises(ValueError, match="one options dict"):
        ours.reset()


@pytest.mark.parametrize("make_fns", [cartpole_fns, pendulum_fns], ids=["CartPole", "Pendulum"])
def test_vec_normalize_and_vec_monitor_match(make_fns):
    ours, ref = pair(make_fns(), seed=11)
    ours, ref = VecNormalize(VecMonitor(ours)), VecNormalize(VecMonitor(ref))
    run_both(ours, ref, steps=200, exclude=("episode",))
    np.testing.assert_array_equal(ours.obs_rms.mean, ref.obs_rms.mean)
    np.testing.assert_array_equal(ours.ret_rms.var, ref.ret_rms.var)

    # VecMonitor alone: the same episode infos (r, l) on the same steps
    ours, ref = pair(make_fns(), seed=12)
    ours, ref = VecMonitor(ours), VecMonitor(ref)
    ours.reset()
    ref.reset()
    rng = np.random.default_rng(1)
    n_episodes = 0
    for _ in range(150):
        act = sample_actions(ours.action_space, ours.num_envs, rng)
        _, _, da, ia = ours.step(act)
        _, _, db, ib = ref.step(act)
        for x, y in zip(ia, ib):
            assert ("episode" in x) == ("episode" in y)
            if "episode" in x:
                n_episodes += 1
                assert (x["episode"]["r"], x["episode"]["l"]) == (
                    y["episode"]["r"],
                    y["episode"]["l"],
                )
    assert n_episodes > 5


# ---------------------------------------------------------- refusals and spaces
def test_refuses_next_step_and_disabled():
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
        venv = SyncVectorEnv(cartpole_fns(2), autoreset_mode=mode)
        with pytest.raises(ValueError, match="SAME_STEP") as err:
            SB3VecEnv(venv)
        assert "autoreset_mode=AutoresetMode.SAME_STEP" in str(err.value)
        venv.close()
    # Gymnasium's default (NEXT_STEP) through make_vec too; SAME_STEP through vector_kwargs works
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync"))
    ok = SB3VecEnv(
        gym.make_vec(
            "CartPole-v1", 2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": SAME}
        )
    )
    assert ok.reset().shape == (2, 4)
    with pytest.raises(TypeError):
        SB3VecEnv(gym.make("CartPole-v1"))


def test_native_smc_gym_vector_env():
    import smc_gym  # noqa: F401  (registers the ids)

    default = gym.make_vec("smc_gym/CartPole-v0", num_envs=4, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="SAME_STEP"):  # NEXT_STEP, the default, is refused
        SB3VecEnv(default)
    venv = gym.make_vec("smc_gym/CartPole-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        autoreset_mode=SAME)
    env = SB3VecEnv(venv)
    obs = env.reset()
    assert obs.shape == (4, *venv.single_observation_space.shape)
    rng = np.random.default_rng(0)
    for _ in range(50):
        obs, rew, done, infos = env.step(sample_actions(env.action_space, 4, rng))
        assert obs.shape[0] == rew.shape[0] == done.shape[0] == len(infos) == 4
        for d, info in zip(done, infos):
            assert ("terminal_observation" in info) == bool(d)


def test_refuses_dict_observations():
    class DictObs(gym.Env):
        observation_space = spaces.Dict({"a": spaces.Box(-1, 1, (2,))})
        action_space = spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    venv = SyncVectorEnv([DictObs, DictObs], autoreset_mode=SAME)
    with pytest.raises(ValueError, match="Dict/Tuple"):
        SB3VecEnv(venv)


# ------------------------------------ a native VectorEnv: terminated and truncated together
# env i: (term_at, trunc_at); env 0 always ends terminated AND truncated on the same step
SCHEDULE = [(5, 5), (4, 7), (None, 6), (7, 3)]


class CounterEnv(gym.Env):
    """obs [k, idx]; terminates at step term_at, truncates (itself, no TimeLimit) at trunc_at."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, idx: int, render_mode=None):
        self.idx, self.render_mode = idx, render_mode
        self.term_at, self.trunc_at = SCHEDULE[idx]
        self.k = self.episodes = 0

    def _obs(self):
        return np.array([self.k, self.idx], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        self.episodes += 1
        return self._obs(), {"episode_no": self.episodes, "t": 0.0}

    def step(self, action):
        self.k += 1
        term = self.k == self.term_at
        trunc = self.k == self.trunc_at
        info = {"k": self.k, "vec": np.array([self.k, 2.0 * self.idx]), "t": 0.1 * self.k}
        if term or trunc:
            info["last"] = True  # present for some envs only: exercises the _key masks
        return self._obs(), float(action[0]) + self.k, term, trunc, info

    def scaled(self, factor):
        return factor * self.idx

    def render(self):
        return np.full((4, 6, 3), 40 * self.idx, dtype=np.uint8)


class CounterVectorEnv(VectorEnv):
    """CounterEnv batched natively (numpy arrays), with SAME_STEP autoreset.

    Like a native batched env, "t" is a plain (N,) array without a mask; the other infos use
    Gymnasium's dict-of-arrays-with-masks convention.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 4):
        self.num_envs = num_envs
        self.single_observation_space = CounterEnv.observation_space
        self.single_action_space = CounterEnv.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.term_at = np.array([-1 if s[0] is None else s[0] for s in SCHEDULE[:num_envs]])
        self.trunc_at = np.array([s[1] for s in SCHEDULE[:num_envs]])
        self.idx = np.arange(num_envs)
        self.k = np.zeros(num_envs, dtype=np.int64)
        self.episodes = np.zeros(num_envs, dtype=np.int64)
        self.calls = 0

    def _obs(self):
        return np.stack([self.k, self.idx], axis=1).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k[:] = 0
        self.episodes += 1
        info = {}
        for i in range(self.num_envs):
            info = self._add_info(info, {"episode_no": int(self.episodes[i])}, i)
        info["t"] = np.zeros(self.num_envs)
        return self._obs(), info

    def step(self, actions):
        actions = np.asarray(actions)
        self.k += 1
        term = self.k == self.term_at
        trunc = self.k == self.trunc_at
        rewards = actions[:, 0].astype(np.float64) + self.k
        t = 0.1 * self.k
        ended = term | trunc
        info: dict = {}
        for i in range(self.num_envs):
            step_info = {
                "k": int(self.k[i]),
                "vec": np.array([self.k[i], 2.0 * i], dtype=np.float64),
            }
            if ended[i]:
                step_info["last"] = True
                step_info["t"] = float(t[i])
                info = self._add_info(
                    info, {"final_obs": self._obs()[i], "final_info": step_info}, i
                )
                self.k[i] = 0
                self.episodes[i] += 1
                info = self._add_info(info, {"episode_no": int(self.episodes[i])}, i)
            else:
                info = self._add_info(info, step_info, i)
        info["t"] = np.where(ended, 0.0, t)  # maskless, every env
        return self._obs(), rewards, term, trunc, info

    def batch_method(self, x):
        self.calls += 1
        return x * 2


def test_native_vector_env_terminated_and_truncated_same_step():
    ours = SB3VecEnv(CounterVectorEnv(4))
    ref = DummyVecEnv([lambda i=i: CounterEnv(i) for i in range(4)])
    dones, truncs, terms = run_both(ours, ref, steps=60)
    # env 0 ends every 5 steps terminated AND truncated: done, TimeLimit.truncated False
    np.testing.assert_array_equal(np.flatnonzero(dones[:, 0]), np.arange(4, 60, 5))
    assert not truncs[:, 0].any()
    assert terms[:, 0].sum() == 12
    assert truncs[:, 2].any() and not terms[:, 2].any()  # env 2: truncations only
    # an ended env's info is its final info; its reset info went to reset_infos
    ours = SB3VecEnv(CounterVectorEnv(4))
    ours.reset()
    for _ in range(4):
        _, _, done, infos = ours.step(np.zeros((4, 1), np.float32))
    assert done.tolist() == [False, True, False, False]
    assert infos[1]["k"] == 4 and infos[1]["last"] is True and infos[1]["t"] == pytest.approx(0.4)
    np.testing.assert_array_equal(infos[1]["terminal_observation"], [4, 1])
    assert ours.reset_infos[1] == {"episode_no": 2, "t": 0.0}
    assert "last" not in infos[0] and "terminal_observation" not in infos[0]


def test_attributes_over_sync_match_dummy():
    fns = [lambda i=i: Monitor(CounterEnv(i, render_mode="rgb_array")) for i in range(3)]
    ours = SB3VecEnv(SyncVectorEnv(fns, autoreset_mode=SAME))
    ref = DummyVecEnv(fns)
    for venv in (ours, ref):
        venv.reset()
    assert ours.get_attr("idx") == ref.get_attr("idx") == [0, 1, 2]
    assert ours.get_attr("idx", indices=[2, 0]) == ref.get_attr("idx", indices=[2, 0]) == [2, 0]
    assert ours.get_attr("render_mode") == ref.get_attr("render_mode")
    assert ours.render_mode == ref.render_mode == "rgb_array"
    assert ours.has_attr("term_at") and not ours.has_attr("nope")
    with pytest.raises(AttributeError):
        ours.get_attr("nope")
    ours.set_attr("marker", 5, indices=1)
    ref.set_attr("marker", 5, indices=1)
    assert ours.get_attr("marker", indices=[1]) == ref.get_attr("marker", indices=[1]) == [5]
    assert ours.env_method("scaled", 10) == ref.env_method("scaled", 10) == [0, 10, 20]
    assert ours.env_method("scaled", factor=3, indices=[1, 2]) == [3, 6]
    assert ours.env_is_wrapped(Monitor) == ref.env_is_wrapped(Monitor) == [True] * 3
    assert ours.env_is_wrapped(gym.wrappers.TimeLimit) == ref.env_is_wrapped(gym.wrappers.TimeLimit)
    np.testing.assert_array_equal(ours.render("rgb_array"), ref.render("rgb_array"))
    assert ours.metadata["render_fps"] == 10
    # VecMonitor sees the sub-envs' Monitor (and warns, as over DummyVecEnv)
    with pytest.warns(UserWarning, match="Monitor"):
        VecMonitor(ours)


def test_attributes_over_native_vector_env():
    vec = CounterVectorEnv(4)
    ours = SB3VecEnv(vec)
    assert ours.render_mode is None
    # the vector env's own attribute, the same object for every index
    got = ours.get_attr("trunc_at")
    assert len(got) == 4 and all(g is vec.trunc_at for g in got)
    assert ours.get_attr("num_envs", indices=[3]) == [4]
    with pytest.raises(AttributeError):
        ours.get_attr("nope")
    # a method runs once on the batch; its result is returned per index
    assert ours.env_method("batch_method", 21, indices=[0, 2]) == [42, 42]
    assert vec.calls == 1
    # set_attr: all indices only
    ours.set_attr("share_time", False)
    assert vec.share_time is False
    with pytest.raises(ValueError, match="all indices"):
        ours.set_attr("share_time", True, indices=[0])
    assert ours.env_is_wrapped(Monitor) == [False] * 4
    # the attribute through a VectorWrapper layer
    wrapped = SB3VecEnv(gym.wrappers.vector.RecordEpisodeStatistics(CounterVectorEnv(4)))
    assert wrapped.get_attr("term_at", indices=[0])[0] is wrapped.vector_env.env.term_at
    assert wrapped.env_is_wrapped(gym.wrappers.vector.RecordEpisodeStatistics) == [True] * 4
    wrapped.reset()
    for _ in range(4):
        _, _, done, infos = wrapped.step(np.zeros((4, 1), np.float32))
    # RecordEpisodeStatistics's nested "episode" dict of arrays, unpacked per env
    assert done[1] and infos[1]["episode"]["l"] == 4 and "episode" not in infos[2]
    assert infos[1]["episode"]["r"] == pytest.approx(sum(range(1, 5)))
    assert "episode" not in wrapped.reset_infos[1]


# --------------------------------------------- unpacking a vector info, key by key
def _unpack_env_by_env(info: dict, index: int, num_envs: int) -> dict:
    """The previous implementation of ``unpack_info`` (one env at a time), as the reference."""
    out = {}
    for key, value in info.items():
        if isinstance(key, str) and key.startswith("_") and key[1:] in info:
            continue
        mask = info.get(f"_{key}") if isinstance(key, str) else None
        if mask is not None and not bool(np.asarray(mask)[index]):
            continue
        if isinstance(value, dict):
            out[key] = _unpack_env_by_env(value, index, num_envs)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == num_envs:
            out[key] = _plain(value[index])
        else:
            out[key] = _plain(value)
    return out


def _random_vector_info(rng: np.random.Generator, n: int, depth: int = 0) -> dict:
    def mask():
        masks = [np.ones(n, bool), rng.random(n) < 0.5, np.zeros(n, bool), (rng.random(n) < 0.5).astype(int)]
        return masks[rng.integers(len(masks))]

    info = {
        "t": rng.normal(size=n), "k": rng.integers(0, 9, n), "ok": rng.random(n) < 0.5,
        "f32": rng.normal(size=n).astype(np.float32), "state": rng.normal(size=(n, 3)),
        "img": rng.integers(0, 255, (n, 2, 2), dtype=np.uint8), "empty": np.zeros((n, 0)),
        "why": np.array([rng.choice(["bounds", None]) for _ in range(n)], dtype=object),
        "obs": np.array([rng.normal(size=2) if rng.random() < 0.7 else None for _ in range(n)] + [0], dtype=object)[:n],
        "shared": rng.normal(size=n + 1), "scalar": np.float64(rng.normal()), "py": 3, "lst": [1, [2]],
        "_orphan": rng.normal(size=n), 7: "non-str key",
    }
    for key in rng.choice([k for k in info if isinstance(k, str) and not k.startswith("_")], size=5, replace=False):
        info[f"_{key}"] = mask()
    if depth < 2:
        info["agents"] = {"a": _random_vector_info(rng, n, depth + 1), "b": _random_vector_info(rng, n, depth + 1)}
        info["_agents"] = mask()
    return info


def _assert_identical(a, b, where=""):
    """The same keys in order, and values of the same types, dtypes and contents."""
    assert list(a) == list(b), where
    for k in a:
        x, y = a[k], b[k]
        assert type(x) is type(y), (where, k, type(x), type(y))
        if isinstance(x, dict):
            _assert_identical(x, y, f"{where}/{k}")
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, (where, k)
            np.testing.assert_array_equal(x, y, err_msg=f"{where}/{k}")
        else:
            assert x == y, (where, k)


def _arrays(d):
    for v in d.values():
        if isinstance(v, dict):
            yield from _arrays(v)
        elif isinstance(v, np.ndarray):
            yield v
            if v.dtype == object:  # and the arrays it holds
                yield from (e for e in v.ravel() if isinstance(e, np.ndarray))


def test_unpack_infos_equals_unpacking_env_by_env():
    """``unpack_infos`` (key by key over the batch) gives exactly the per-env dicts of the
    previous env-by-env unpacking: keys and their order, masks (all, some, none, int masks),
    nested dicts, Python scalars for NumPy ones, object arrays, values without a batch axis;
    every array an own copy, sharing memory with neither the vector info nor another env."""
    rng = np.random.default_rng(0)
    for trial in range(60):
        n = int(rng.integers(1, 7))
        info = _random_vector_info(rng, n)
        got = unpack_infos(info, n)
        assert len(got) == n
        for i in range(n):
            _assert_identical(got[i], _unpack_env_by_env(info, i, n), f"trial {trial}, env {i}")
            _assert_identical(unpack_info(info, i, n), got[i])
        rows = rng.permutation(n)[: max(1, n // 2)].tolist()
        for i, d in zip(rows, unpack_infos(info, n, rows)):
            _assert_identical(d, _unpack_env_by_env(info, i, n), f"trial {trial}, rows {rows}")
        source = list(_arrays(info))
        handed = [a for d in got for a in _arrays(d)]
        for j, a in enumerate(handed):
            assert not any(np.shares_memory(a, s) for s in source)
            assert not any(np.shares_memory(a, b) for b in handed[j + 1:])
    # and SB3VecEnv hands them out: a row is its own, writing to it changes no other env's
    env = SB3VecEnv(CounterVectorEnv(4))
    env.reset()
    _, _, _, infos = env.step(np.zeros((4, 1), np.float32))
    infos[0]["vec"][:] = -1.0
    assert infos[1]["vec"].tolist() == [1.0, 2.0] and type(infos[1]["k"]) is int


# -------------------------------------------------------------- PPO, bit for bit
@pytest.mark.parametrize(
    "make_fns", [lambda: cartpole_fns(2), lambda: pendulum_fns(2)], ids=["CartPole", "Pendulum"]
)
def test_ppo_bit_identical_to_dummy(make_fns):
    import torch
    from stable_baselines3 import PPO

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        params = []
        for venv in (
            SB3VecEnv(SyncVectorEnv(make_fns(), autoreset_mode=SAME)),
            DummyVecEnv(make_fns()),
        ):
            model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu")
            model.learn(512)
            params.append(model.policy.state_dict())
            venv.close()
    finally:
        torch.set_num_threads(threads)
    a, b = params
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
