"""The batched training env of a run: ``smc-train --vec native`` (without ``--vec``: chosen by
:func:`train.targets.choose_vec` for smc_gym ids and the USV formations with enough envs).

:func:`build_native_vec_env` gives SB3 one batch of ``n_envs`` training envs, a
:class:`TrainingVectorEnv` (Gymnasium ``VectorEnv``, ``SAME_STEP`` autoreset) seen through
:class:`NativeSB3VecEnv` (:class:`train.vec_env.SB3VecEnv`); VecNormalize goes on top as on
the dummy path. What the dummy path does per single env, this does for the batch:

* **members**: each member of the training mixture (``train_scenarios`` x ``train_variants``,
  :func:`train.envs.train_mixture`) is one vector env in Gymnasium's ``DISABLED`` autoreset
  mode: the id's native vector env (``gym.make_vec(..., vectorization_mode=
  "vector_entry_point", autoreset_mode=DISABLED)``) when it has one that supports it, else a
  ``SyncVectorEnv`` of the run's single envs (``vec_backend`` says which: ``native`` or
  ``sync``). Batch slot ``i`` runs member ``i mod M`` for the whole run (the dummy path draws
  the member per episode from its seed; here each member has ``n_envs / M`` slots, rounded,
  so ``n_envs >= M`` is required);
* **seed range**: slot ``i`` draws each episode's seed from ``train_seed_range`` with its
  own generator (seeded from the run seed and ``i`` as :class:`train.shaping.SeedRange`, and
  re-seeded with ``seed + i`` by a seeded reset, as SB3 seeds the first one); the ended envs
  are reset with those seeds through ``options={"reset_mask": ...}``;
* **shaping**: the chatter / absolute-error / action / termination terms of the run on the
  batch (:class:`BatchShaping`, the formulas of :mod:`train.shaping`), and the observation
  selection ``obs_indices``; pure RL acts through Gymnasium's vector ``RescaleAction`` to
  [-1, 1] (``rescale_action``); with ``action_repeat`` > 1 a member is a ``SyncVectorEnv`` of
  single envs that each hold the agent's action (:class:`train.shaping.ActionRepeat`);
* **episode statistics**: SB3's ``Monitor`` record (``info["episode"]``: shaped return,
  length, seconds) in the ended env's final info;
* **USV formations** (``group`` > 1): each slot is one formation whose F followers are F SB3
  entries (:class:`train.multiagent.FollowerView`).

Resume: each slot's episode is recorded (its seed generator's state, the episode seed, the
actions since the reset; :meth:`TrainingVectorEnv.get_replay_state`) in the checkpoint's
``state.json`` / ``arrays.npz`` (no pickle), and a resumed run replays every slot's episode
on a fresh batch (:meth:`TrainingVectorEnv.set_replay_state`): slots whose episodes are
shorter start later in the replay, so each ends at its checkpointed step with the plant,
scenario, base-controller, shaping and statistics states of the uninterrupted run.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space

from smc_gym.errors import ConfigError, SmcGymError
from train.run_config import RunConfig
from train.shaping import (
    abs_error_term,
    action_repeat_of,
    action_term,
    agent_dt,
    chatter_high,
    chatter_term,
    selected_box,
    tracked_error,
)
from train.vec_env import SB3VecEnv

_DISABLED = AutoresetMode.DISABLED


def member_vector_env(spec: dict[str, Any], scenario: str | None, run: RunConfig, n: int) -> tuple[VectorEnv, str]:
    """``n`` envs of one mixture member in ``DISABLED`` autoreset mode (no shaping, no
    ``obs_indices``) and which backend built them: ``"native"`` or ``"sync"``."""
    from train.envs import make_single_env

    kw = dict(run.env_kwargs or {})
    if scenario is not None:
        kw["scenario"] = scenario
    if spec["kind"] == "residual":
        kw.update(base=spec["base"], base_action_in_obs=bool(run.base_action_in_obs))
    es = gym.spec(spec["env_id"])
    # with an action repeat > 1 the members are single envs, each holding the agent's action
    # (train.shaping.ActionRepeat): a DISABLED-mode vector env cannot stop the envs whose
    # episode ended inside a block while the others go on
    if es.vector_entry_point is not None and (spec["kind"] != "rl" or action_repeat_of(run) == 1):
        try:
            venv = gym.make_vec(spec["env_id"], num_envs=n, vectorization_mode="vector_entry_point",
                                autoreset_mode=_DISABLED, **kw)
        except (TypeError, SmcGymError):  # no DISABLED mode (yet): the single envs below
            venv = None
        if venv is not None and venv.metadata.get("autoreset_mode") != _DISABLED:
            venv.close()
            venv = None
        if venv is not None:
            if spec["kind"] == "rl" and run.rescale_action and isinstance(venv.single_action_space, gym.spaces.Box):
                venv = gym.wrappers.vector.RescaleAction(venv, -1.0, 1.0)
            return venv, "native"
    one = run.replace(obs_indices=None)
    fns = [lambda: make_single_env(spec, scenario, one, training=False) for _ in range(n)]
    return SyncVectorEnv(fns, autoreset_mode=_DISABLED), "sync"


def _arr(info: dict[str, Any], key: str, n: int) -> np.ndarray:
    v = info.get(key)
    if v is None:
        raise ConfigError(f"--vec native: the training env's info has no {key!r} (needed by the reward shaping); "
                          "train this config with --vec dummy")
    return np.asarray(v, dtype=np.float64).reshape(n, -1)


class BatchShaping:
    """The run's training reward terms on a batch of ``n`` entries (the formulas of
    :mod:`train.shaping`, applied in the wrappers' order: chatter, absolute error, action,
    termination; ``action_first``: the action term before the chatter term, the order of the
    parameter-shared USV env). ``high``: the actuator limits of the chatter term, ``dt``: the
    seconds the action term weighs a step with, ``pos``: the tracked states of the
    absolute-error term (:meth:`of` reads them from one single env of the member)."""

    def __init__(self, run: RunConfig, n: int, high: np.ndarray, dt: float, pos: list[int] | tuple = (),
                 action_first: bool = False) -> None:
        self.n = n
        self.chatter = float(run.chatter_coef or 0.0)
        self.abs_error = float(run.abs_error_coef or 0.0)
        self.e_scale = float(run.abs_error_scale or 1.0)
        self.action = float(run.action_coef or 0.0)
        self.termination = float(run.termination_penalty or 0.0)
        self.high, self.dt, self.pos = np.asarray(high, dtype=np.float64), float(dt), list(pos)
        self.action_first = bool(action_first)
        self.u_prev = np.zeros((n, self.high.size))
        self.has_prev = np.zeros(n, dtype=bool)
        self.t_prev = np.zeros(n)

    @classmethod
    def of(cls, run: RunConfig, proto: gym.Env, n: int) -> BatchShaping:
        """The shaping of the single env ``proto``'s wrappers (:func:`train.envs.make_single_env`);
        the action term's seconds per agent step from the ``agent_period`` anywhere along its
        wrapper chain (:func:`train.shaping.agent_dt`)."""
        return cls(run, n, chatter_high(proto), agent_dt(proto), getattr(proto.unwrapped, "position_index", ()) or ())

    def reset(self, mask: np.ndarray, info: dict[str, Any]) -> None:
        self.has_prev[mask] = False
        if self.abs_error > 0:
            self.t_prev[mask] = _arr(info, "t", self.n)[mask, 0]

    def apply(self, r: np.ndarray, a: np.ndarray, info: dict[str, Any], term: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=np.float64).copy()
        if self.action > 0 and self.action_first:
            r -= self.action * self.dt * action_term(a)
        if self.chatter > 0:
            u = _arr(info, "control", self.n)
            r[self.has_prev] -= self.chatter * chatter_term(u, self.u_prev, self.high)[self.has_prev]
            self.u_prev, self.has_prev = u, np.ones(self.n, dtype=bool)
        if self.abs_error > 0:
            t = _arr(info, "t", self.n)[:, 0]
            if self.pos:
                e = tracked_error(_arr(info, "state", self.n), _arr(info, "reference", self.n), self.pos)
                r -= abs_error_term(self.abs_error, e, t - self.t_prev, self.e_scale)
            self.t_prev = t
        if self.action > 0 and not self.action_first:
            r -= self.action * self.dt * action_term(a)
        if self.termination > 0:
            r[np.asarray(term, dtype=bool)] -= self.termination
        return r


def _scatter(dst: dict[str, Any], src: dict[str, Any], rows: np.ndarray, take: np.ndarray, n: int, N: int) -> None:
    """Copy the vector info ``src`` (of ``n`` envs) rows ``take`` into ``dst`` (of ``N`` envs)
    rows ``rows[take]``, with Gymnasium's ``_key`` masks (nested dicts recursively)."""
    for key, value in src.items():
        if isinstance(key, str) and key.startswith("_"):
            continue
        mask = src.get(f"_{key}")
        sel = take if mask is None else take & np.asarray(mask, dtype=bool)
        if isinstance(value, dict):
            sub = dst.setdefault(key, {})
            if isinstance(sub, dict):
                _scatter(sub, value, rows, sel, n, N)
            continue
        v = np.asarray(value)
        if v.ndim == 0 or v.shape[0] != n:
            v = np.broadcast_to(v, (n, *v.shape))
        if key not in dst:
            dst[key] = np.zeros((N, *v.shape[1:]), dtype=v.dtype)
            dst[f"_{key}"] = np.zeros(N, dtype=bool)
        elif dst[key].shape[1:] != v.shape[1:]:
            continue  # members disagree on this entry's shape: left to each member's own rows
        if dst[key].dtype != v.dtype and v.dtype.kind == "O":
            dst[key] = dst[key].astype(object)
        dst[key][rows[sel]] = v[sel]
        dst[f"_{key}"][rows[sel]] = True


class TrainingVectorEnv(VectorEnv):
    """The batch of training envs of a run (``SAME_STEP`` autoreset); see the module docstring.

    ``members``: (vector env, its slots, its :class:`BatchShaping`) per mixture member, each
    vector env in ``DISABLED`` mode over its slots. A slot is one episode stream (one seed
    generator, one replay record); with ``group`` G > 1 each slot holds G SB3 entries that end
    together (the followers of one USV formation: the member's observations, rewards and
    per-entry infos then have shape (n, G, ...)), entry ``g G + f`` being follower f of slot g.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, members: list[tuple[VectorEnv, np.ndarray, BatchShaping]], obs_indices: list[int] | None,
                 seed_range: tuple[int, int], slot_seeds: list[int], backend: str, group: int = 1) -> None:
        self.members = members
        self.group = G = int(group)
        self.n_slots = S = sum(len(rows) for _, rows, _ in members)
        self.num_envs = N = S * G
        first = members[0][0]
        for venv, _, _ in members[1:]:
            if venv.single_observation_space != first.single_observation_space or \
                    venv.single_action_space != first.single_action_space:
                raise ConfigError("--vec native: all members of the training mixture must have the same spaces")
        box = first.single_observation_space
        self.obs_indices = None
        if obs_indices is not None:
            self.obs_indices, box = selected_box(box, obs_indices)
        self.single_observation_space = box
        self.single_action_space = first.single_action_space
        self.observation_space = batch_space(box, N)
        self.action_space = batch_space(self.single_action_space, N)
        self.vec_backend = backend
        lo, hi = seed_range
        if not 0 <= lo < hi:
            raise ConfigError(f"train_seed_range must be [low, high) with 0 <= low < high, got [{lo}, {hi})")
        self.low, self.high = int(lo), int(hi)
        self._seed_rngs = [np.random.default_rng(s) for s in slot_seeds]
        self.episode_seed: list[int | None] = [None] * S
        self._actions: list[list[np.ndarray]] = [[] for _ in range(S)]
        self._ret, self._len = np.zeros((S, G)), np.zeros((S, G), dtype=np.int64)
        self._t0 = np.full(S, time.time())
        # the statistics of the episodes that ended at the last step (Monitor's record)
        self._final_ret, self._final_len, self._final_t = np.zeros((S, G)), np.zeros((S, G), dtype=np.int64), np.zeros(S)
        self._staged: dict[int, dict[str, Any]] = {}
        self._staged_entries: set[int] = set()

    # ------------------------------------------------------------------ helpers
    def _select(self, obs: np.ndarray) -> np.ndarray:
        """A member's observations as (n, G, d), ``obs_indices`` applied."""
        obs = np.asarray(obs)
        if self.group == 1:
            obs = obs[:, None]
        return obs if self.obs_indices is None else obs[..., self.obs_indices]

    def _entries(self, x: np.ndarray) -> np.ndarray:
        return x.reshape(x.shape[0] * self.group, *x.shape[2:])

    def _flat_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """Slot-level vector infos as entry-level ones (G > 1): (S, G, ...) rows are split,
        (S, ...) rows and the masks repeated per entry."""
        if self.group == 1:
            return info
        out: dict[str, Any] = {}
        for k, v in info.items():
            if isinstance(v, dict):
                out[k] = self._flat_info(v)
            elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[1] == self.group and not k.startswith("_"):
                out[k] = self._entries(v)
            elif isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == self.n_slots:
                out[k] = np.repeat(v, self.group, axis=0)
            else:
                out[k] = v
        return out

    def _draw(self, rows: np.ndarray) -> list[int]:
        seeds = []
        for i in rows:
            s = int(self._seed_rngs[i].integers(self.low, self.high))
            self.episode_seed[i] = s
            seeds.append(s)
        return seeds

    def _start(self, rows: np.ndarray) -> None:
        for i in rows:
            self._actions[i] = []
        self._ret[rows], self._len[rows], self._t0[rows] = 0.0, 0, time.time()

    def _obs_buffer(self) -> np.ndarray:
        sp = self.single_observation_space
        return np.zeros((self.n_slots, self.group, *sp.shape), dtype=sp.dtype)

    # ------------------------------------------------------------------ reset / step
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if options:
            raise ConfigError(f"--vec native: reset options are not supported, got {sorted(options)}")
        S, G = self.n_slots, self.group
        if isinstance(seed, (int, np.integer)):
            seed = [int(seed) + i for i in range(S)]  # slot g gets seed + g (SuperSuit: formation g)
        elif seed is not None:
            if len(seed) != self.num_envs:
                raise ValueError(f"TrainingVectorEnv: need {self.num_envs} seeds, got {len(seed)}")
            seed = list(seed)[::G]
        if seed is not None:
            for i, s in enumerate(seed):
                if s is not None:  # as SeedRange: a given seed re-seeds the episode-seed generator
                    self._seed_rngs[i] = np.random.default_rng(int(s))
        obs = self._obs_buffer()
        info: dict[str, Any] = {}
        for venv, rows, shaping in self.members:
            n = len(rows)
            o, inf = venv.reset(seed=self._draw(rows))
            shaping.reset(np.ones(n * G, dtype=bool), inf)
            self._start(rows)
            obs[rows] = self._select(o)
            _scatter(info, inf, rows, np.ones(n, dtype=bool), n, S)
        return self._entries(obs), self._flat_info(info)

    def step(self, actions):
        S, G = self.n_slots, self.group
        actions = np.asarray(actions).reshape(S, G, *self.single_action_space.shape)
        obs = self._obs_buffer()
        rew, term, trunc = np.zeros((S, G)), np.zeros((S, G), dtype=bool), np.zeros((S, G), dtype=bool)
        info: dict[str, Any] = {}
        final_info: dict[str, Any] = {}
        final_obs = np.zeros_like(obs)
        for venv, rows, shaping in self.members:
            o, r, te, tr, inf, ended, o_end, inf_reset = self._step_member(venv, rows, shaping, actions[rows])
            n = len(rows)
            obs[rows], rew[rows], term[rows], trunc[rows] = o, r, te, tr
            final_obs[rows] = o_end
            _scatter(info, inf, rows, ~ended, n, S)
            if ended.any():
                _scatter(info, inf_reset, rows, ended, n, S)
                _scatter(final_info, inf, rows, ended, n, S)
        done = (term | trunc).any(axis=1)
        if done.any():
            final_info["episode"] = {"r": np.round(self._final_ret, 6), "l": self._final_len.copy(),
                                     "t": np.repeat(np.round(self._final_t, 6)[:, None], G, axis=1)}
            final_info["_episode"] = done.copy()
            info.update(final_obs=self._entries(final_obs), _final_obs=done.copy(), final_info=final_info,
                        _final_info=done.copy())
        e = self._entries
        return e(obs), e(rew), e(term), e(trunc), self._flat_info(info)

    def _step_member(self, venv: VectorEnv, rows: np.ndarray, shaping: BatchShaping, a: np.ndarray, replay=None):
        n, G = len(rows), self.group
        o, r, te, tr, inf = venv.step(a[:, 0] if G == 1 else a)
        te = np.asarray(te, dtype=bool).reshape(n, G)
        tr = np.asarray(tr, dtype=bool).reshape(n, G)
        r = shaping.apply(np.asarray(r).reshape(n * G), a.reshape(n * G, -1), inf, te.reshape(n * G)).reshape(n, G)
        for j, i in enumerate(rows):
            self._actions[i].append(np.array(a[j], copy=True))
        self._ret[rows] += r
        self._len[rows] += 1
        ended = (te | tr).any(axis=1)
        o = self._select(o).copy()
        o_end = o.copy()
        inf_reset: dict[str, Any] = {}
        if ended.any():
            er = rows[ended]
            self._final_ret[er], self._final_len[er] = self._ret[er], self._len[er]
            self._final_t[er] = time.time() - self._t0[er]
            seeds: list[int | None] = [None] * n
            drawn = self._draw(er) if replay is None else [replay[i] for i in er]
            for j, s in zip(np.flatnonzero(ended), drawn):
                seeds[j] = s
            o2, inf_reset = venv.reset(seed=seeds, options={"reset_mask": ended.copy()})
            shaping.reset(np.repeat(ended, G), inf_reset)
            self._start(er)
            o[ended] = self._select(o2)[ended]
        return o, r, te, tr, inf, ended, o_end, inf_reset

    def close(self, **kwargs: Any) -> None:
        for venv, _, _ in self.members:
            venv.close()

    # ------------------------------------------------------------------ resume
    # (per SB3 entry ``index``; entry g G + f belongs to slot g, whose record entry g G holds)
    def get_seed_state(self, index: int) -> dict:
        return self._seed_rngs[index // self.group].bit_generator.state

    def set_seed_state(self, state: dict, index: int) -> None:
        self._seed_rngs[index // self.group].bit_generator.state = state

    def get_replay_state(self, index: int) -> dict[str, Any]:
        """Entry ``index``'s record: its slot's seed generator state, episode seed and the actions
        since the reset, (steps, G, *action shape) (an empty array for the slot's other entries)."""
        g, f = divmod(int(index), self.group)
        acts = self._actions[g] if f == 0 else []
        shape = (self.group, *(self.single_action_space.shape or ()))
        a = np.stack(acts) if acts else np.zeros((0, *shape), dtype=self.single_action_space.dtype)
        return {"native": True, "seed_state": self.get_seed_state(index), "episode_seed": self.episode_seed[g],
                "actions": a}

    def set_replay_state(self, state: dict[str, Any], index: int) -> int:
        """Stage entry ``index``'s record; once every entry's is in, replay every slot (returns the
        batch steps replayed then, else 0)."""
        if not state.get("native"):
            raise ConfigError("this checkpoint was saved by --vec dummy/subproc; resume it with --vec dummy")
        if int(index) % self.group == 0:
            self._staged[int(index) // self.group] = state
        self._staged_entries.add(int(index))
        if len(self._staged_entries) < self.num_envs:
            return 0
        staged, self._staged, self._staged_entries = self._staged, {}, set()
        return sum(self._replay(venv, rows, shaping, staged) for venv, rows, shaping in self.members)

    def _replay(self, venv: VectorEnv, rows: np.ndarray, shaping: BatchShaping, staged: dict[int, dict]) -> int:
        G = self.group
        seeds = [staged[i].get("episode_seed") for i in rows]
        for i in rows:
            self._seed_rngs[i].bit_generator.state = staged[i]["seed_state"]
        if any(s is None for s in seeds):  # never reset: SB3 resets the batch itself
            return 0
        acts = [np.asarray(staged[i]["actions"]) for i in rows]
        lengths = np.array([len(x) for x in acts])
        T = int(lengths.max())
        start = T - lengths  # each slot's episode starts so that it ends at step T
        n = len(rows)
        _, inf = venv.reset(seed=[int(s) for s in seeds])
        shaping.reset(np.ones(n * G, dtype=bool), inf)
        self._start(rows)
        by_seed = dict(zip(rows, seeds))
        zero = np.zeros((n, G, *self.single_action_space.shape), dtype=self.single_action_space.dtype)
        for k in range(T + 1):
            begin = (start == k) & (k > 0)
            if begin.any():  # a slot's recorded episode starts: reset it as it was
                _, inf = venv.reset(seed=[int(s) if b else None for s, b in zip(seeds, begin)],
                                    options={"reset_mask": begin.copy()})
                shaping.reset(np.repeat(begin, G), inf)
                self._start(rows[begin])
            if k == T:
                break
            a = zero.copy()
            on = start <= k
            for j in np.flatnonzero(on):
                a[j] = acts[j][k - start[j]].reshape(a.shape[1:])
            ended = self._step_member(venv, rows, shaping, a, replay=by_seed)[5]
            if (ended & on).any():
                bad = rows[ended & on].tolist()
                raise RuntimeError(f"--vec native resume: the replay of envs {bad} ended before their checkpointed step")
        for i in rows:  # the draws above were replays: the generators are the checkpoint's
            self._seed_rngs[i].bit_generator.state = staged[i]["seed_state"]
            self.episode_seed[i] = int(by_seed[i])
        return T


class NativeSB3VecEnv(SB3VecEnv):
    """:class:`train.vec_env.SB3VecEnv` over a :class:`TrainingVectorEnv`, whose per-slot
    methods (replay and seed states, which ``train.checkpoint`` calls through ``env_method``)
    are called once per requested index with ``index=i``."""

    PER_SLOT = ("get_replay_state", "set_replay_state", "get_seed_state", "set_seed_state")

    @property
    def vec_backend(self) -> str:
        return self.vector_env.vec_backend

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name in self.PER_SLOT:
            fn = getattr(self.vector_env, method_name)
            return [fn(*method_args, index=i, **method_kwargs) for i in self._get_indices(indices)]
        return super().env_method(method_name, *method_args, indices=indices, **method_kwargs)


def native_refusal(spec: dict[str, Any], run: RunConfig | dict[str, Any], n_envs: int) -> str | None:
    """Why ``--vec native`` cannot train this config (None: it can)."""
    from train.envs import train_mixture

    M = len(train_mixture(RunConfig.of(run)))
    what = "formation" if spec.get("kind") == "multiagent" else "env"
    if n_envs < M:
        return (f"--vec native runs mixture member i mod {M} in {what} i: --n-envs {n_envs} is fewer than the {M} "
                f"members (train_scenarios x train_variants); give --n-envs >= {M}, or --vec dummy")
    return None


def mixture_slots(run: RunConfig, n_envs: int) -> list[tuple[str | None, RunConfig, np.ndarray]]:
    """(scenario, run config, slots) of each mixture member: member m runs slots m, m + M, ..."""
    from train.envs import train_mixture

    mix = train_mixture(run)
    return [(sc, r, np.arange(m, n_envs, len(mix))) for m, (sc, r) in enumerate(mix)]


def slot_seeds(seed: int, n: int) -> list[int]:
    """The initial episode-seed generator seeds of slots 0..n-1 (as :func:`train.envs.train_env_fn`)."""
    return [int(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(n)]


def build_native_vec_env(spec: dict[str, Any], run: RunConfig | dict[str, Any], seed: int, n_envs: int) -> NativeSB3VecEnv:
    """The SB3 VecEnv of ``--vec native`` for a single-agent run (see the module docstring)."""
    from train.envs import make_single_env

    run = RunConfig.of(run)
    why = native_refusal(spec, run, n_envs)
    if why:
        raise ConfigError(why)
    members, backends = [], set()
    for scenario, r, rows in mixture_slots(run, n_envs):
        venv, backend = member_vector_env(spec, scenario, r, len(rows))
        proto = make_single_env(spec, scenario, r.replace(obs_indices=None), training=False)
        members.append((venv, rows, BatchShaping.of(r, proto, len(rows))))
        proto.close()
        backends.add(backend)
    lo, hi = run.train_seed_range or (0, 900)
    tv = TrainingVectorEnv(members, None if run.obs_indices is None else list(run.obs_indices), (int(lo), int(hi)),
                           slot_seeds(seed, n_envs), "+".join(sorted(backends)))
    return NativeSB3VecEnv(tv)
