"""The step protocol of every smc-gym env, written once over the arithmetic backend.

One control step is, for every env (single plant env :class:`~smc_gym.envs.base.SMCEnv`,
its native vector env :class:`~smc_gym.envs.vector.SMCVectorEnv`, the USV parallel env, its
single-agent view and its vector env), the one function :func:`protocol_step`::

    check (validate, clip) -> integrate (actuate, RK4 with sub-steps, ZOH) -> divergence
    (+ the env's extra checks) -> commit (sensors, reference, observation, reward, task
    termination) -> outcome (termination, truncation) -> infos

evaluated with a backend ``xp`` (:mod:`smc_gym.backend`): ``SCALAR`` for one env (Python
floats and bools, no numpy call on the hot path), ``ARRAY`` for a batch (``(N,)`` masks over
the envs; envs that ended or reset this step are masked out). The env supplies the plant
and task parts as one set of hooks (:class:`EpisodeStep` lists them), which a single env
implements on bools and a vector env on masks. Its rules:

* :func:`divergence` / :func:`state_check`: a non-finite state or one beyond the state
  bounds ends the episode (``terminated``, ``info["diverged"]``, ``info["termination"]``
  the reason);
* :func:`episode_end`: task termination, then truncation at ``max_steps`` (never both);
* :func:`outcome`: what a step hands out (the last finite observation and reward 0 where
  the step diverged; in a batch, Gymnasium's ``NEXT_STEP`` autoreset: a resetting env is
  neither terminated nor truncated).

What wraps around the flow is the env's own: a single env refuses a step after its episode
ended (``ResetNeeded``); :class:`BatchStep` (the vector envs) decides which envs are live,
resetting or frozen before the flow (Gymnasium's three autoreset modes) and resets the
ended envs after it in ``SAME_STEP``.
"""

from __future__ import annotations

import math
from operator import le

import gymnasium as gym
import numpy as np

from smc_gym.backend import ARRAY, SCALAR

NON_FINITE = "non_finite"
BEYOND_BOUNDS = "state_bounds"


def divergence(x, bounds, xp=SCALAR):
    """The divergence check of a new state.

    ``SCALAR``: ``x`` a sequence of floats and ``bounds`` one bound per entry; returns None
    or the reason the episode ends (``"non_finite"`` if any entry is NaN/inf, else
    ``"state_bounds"``). One pass: a NaN fails every comparison, so the bound test also
    catches non-finite states.

    ``ARRAY``: ``x`` an array whose last axis is the env (``(n_state, N)``, ``(6, n, N)``),
    ``bounds`` an array broadcasting against it (or None: no bounds); returns the masks
    ``(non_finite, beyond)`` over the envs, ``beyond`` only for finite states.
    """
    if xp.scalar:
        if all(map(le, map(abs, x), bounds)):  # |v| <= b: the common case in C (NaN fails it too)
            return None
        for v, b in zip(x, bounds):
            if not -b <= v <= b:
                return BEYOND_BOUNDS if all(map(math.isfinite, x)) else NON_FINITE
        return None
    axes = tuple(range(x.ndim - 1))
    non_finite = ~np.isfinite(x).all(axis=axes)
    if bounds is None:
        return non_finite, np.zeros_like(non_finite)
    if non_finite.any():
        with np.errstate(invalid="ignore"):  # NaN compared with a bound
            return non_finite, (np.abs(x) > bounds).any(axis=axes) & ~non_finite
    return non_finite, (np.abs(x) > bounds).any(axis=axes)


def state_check(x, bounds, xp=SCALAR):
    """:func:`divergence` as the protocol's ``(bad, beyond)``: ``bad`` the state diverged,
    ``beyond`` it is finite but beyond the bounds (the reason, see :func:`reason`).
    ``SCALAR``: bools; ``ARRAY``: (N,) masks."""
    if xp.scalar:
        return CHECK[divergence(x, bounds)]
    non_finite, beyond = divergence(x, bounds, ARRAY)
    return non_finite | beyond, beyond


#: :func:`divergence`'s SCALAR answer as :func:`state_check`'s ``(bad, beyond)``
CHECK = {None: (False, False), BEYOND_BOUNDS: (True, True), NON_FINITE: (True, False)}


def reason(beyond: bool) -> str:
    """``info["termination"]`` of a diverged step: beyond the state bounds, else non-finite."""
    return BEYOND_BOUNDS if beyond else NON_FINITE


def episode_end(ok, task_done, k, max_steps: int, xp=SCALAR):
    """``(terminated, truncated)`` after a step: the task's termination where the step is
    ``ok`` (finite, within bounds), divergence (terminated) where it is not; truncation at
    ``max_steps`` unless terminated. ``SCALAR``: bools; ``ARRAY``: (N,) masks."""
    if xp.scalar:
        terminated = bool(task_done) if ok else True
        return terminated, (not terminated) and k >= max_steps
    terminated = (ok & task_done) | ~ok
    return terminated, ok & ~terminated & (k >= max_steps)


def outcome(live, bad, obs, last_obs, reward, task_done, k, max_steps: int, xp=ARRAY, zero=0.0):
    """What a step hands out: ``(obs, reward, terminated, truncated, diverged)``.

    ``live``: the step ran (a batch: the envs not autoresetting at this call; one env:
    True); ``bad``: it diverged (state or outputs non-finite / beyond bounds). A diverged
    step returns the last finite observation (a copy), reward ``zero`` and ``terminated``;
    in a batch, resetting envs return their first observation, reward 0, neither terminated
    nor truncated (Gymnasium's ``NEXT_STEP`` autoreset). ``SCALAR``: bools, ``obs`` a fresh
    array (None when ``bad``); ``ARRAY``: (N,) masks, (N, n_obs) observations.
    """
    if xp.scalar:
        if bad:
            return last_obs.copy(), zero, True, False, True
        terminated = bool(task_done)
        return obs, reward, terminated, (not terminated) and k >= max_steps, False
    diverged = bad & live
    ok = live & ~bad
    obs_out = np.where((ok | ~live)[:, None], obs, last_obs)
    terminated, truncated = episode_end(ok, task_done, k, max_steps, ARRAY)
    return obs_out, np.where(ok, reward, zero), terminated & live, truncated, diverged


def protocol_step(env, actions, xp=SCALAR, live=True, resetting=False, check=None):
    """One control step of ``env`` under ``actions``, the protocol's only control flow.

    ``xp``: ``SCALAR`` (one env; ``live`` True, ``resetting`` False) or ``ARRAY`` (a batch;
    ``live`` the (N,) mask of envs that step, ``resetting`` those reset inside
    ``_integrate``). ``check`` replaces ``env._check`` (a view that validates its own action
    layout). The hooks are :class:`EpisodeStep`'s. Returns
    ``(obs, reward, terminated, truncated, infos)``."""
    a = env._check(actions) if check is None else check(actions)
    x_new, extra = env._integrate(a, resetting)
    bad, beyond = env._diverges(x_new, extra)
    obs, reward, task_done, bad_outputs = env._commit(live, bad, x_new, extra)
    obs, reward, terminated, truncated, diverged = outcome(
        live, bad | bad_outputs, obs, env._last_obs, reward, task_done, env._k, env.max_steps, xp,
        env._diverged_reward)
    infos = env._step_infos(live, diverged, beyond, terminated, truncated, extra)
    return obs, reward, terminated, truncated, infos


class EpisodeStep:
    """The hooks of :func:`protocol_step`, one set for single envs (``SCALAR``: bools,
    floats) and vector envs (``ARRAY``: (N,) masks):

    * ``_check(actions) -> a``: validated, clipped actions (``InvalidActionError``);
    * ``_integrate(a, resetting) -> (x_new, extra)``: actuate and integrate from the
      current state (a batch first resets the ``resetting`` envs; the random draws are per
      env, so the order of resets and integration changes no number); ``extra``: what the
      later hooks need (the applied control, sensor/actuator states, measurements);
    * ``_diverges(x_new, extra) -> (bad, beyond)``: :func:`state_check` plus the env's own
      checks (e.g. a measured acceleration); ``beyond``: the reason is the state bounds;
    * ``_commit(live, bad, x_new, extra) -> (obs, reward, task_done, bad_outputs)``: take
      the new state where the step did not diverge (advance the step counter ``_k``) and
      return the outputs at t_(k+1); ``bad_outputs``: they are non-finite (the hook keeps
      ``_last_obs``, the last finite observation, for :func:`outcome`). One env returns
      ``(None, 0.0, False, False)`` when ``bad``, without computing outputs;
    * ``_step_infos(live, diverged, beyond, terminated, truncated, extra) -> infos``: the
      step's info (a single env also ends its episode here and records its history);

    and the state ``_k``, ``max_steps``, ``_last_obs``, ``_diverged_reward`` (the reward of
    a diverged step). This class gives the defaults of a single env.
    """

    _diverged_reward = 0.0
    _bound_list: tuple = ()

    def _diverges(self, x_new, extra):
        return CHECK[divergence(x_new, self._bound_list)]  # state_check on SCALAR, one call less


def set_autoreset_mode(env, mode) -> None:
    """Give the vector env ``env`` the autoreset ``mode`` (an ``AutoresetMode`` or its value
    ``"NextStep"``, ``"SameStep"``, ``"Disabled"``) and its own metadata dict holding it (never
    the class dict, which every instance shares); a wrong value is a ``ValueError`` naming
    ``env.env_id``."""
    modes = gym.vector.AutoresetMode
    if not isinstance(mode, modes):
        try:
            mode = modes(mode)
        except (ValueError, TypeError):
            raise ValueError(
                f"{env.env_id}: autoreset_mode must be a gymnasium.vector.AutoresetMode or one of "
                f"{[m.value for m in modes]}, got {mode!r}"
            ) from None
    env.autoreset_mode = mode
    env.metadata = {**type(env).metadata, "autoreset_mode": mode}


class BatchStep(EpisodeStep):
    """A batch of N envs (``ARRAY``): Gymnasium 1.x's three autoreset modes around
    :func:`protocol_step` (``self.autoreset_mode``, an :class:`gymnasium.vector.AutoresetMode`,
    also ``self.metadata["autoreset_mode"]``), masked resets and Gymnasium's vector infos.

    Used by :class:`~smc_gym.envs.vector.SMCVectorEnv` and
    :class:`~smc_gym.envs.usv_vector.USVFormationVectorEnv`, which implement the protocol's
    hooks (:class:`EpisodeStep`) on (N,) masks; ``_done`` (N,) marks the envs whose episode
    ended at the previous call. Before the flow, the mode decides which envs are live
    (``live``), reset inside ``_integrate`` (``resetting``) or frozen (``self._frozen``, which
    ``_commit`` leaves untouched); after it, the frozen envs' outcome is restored and
    ``SAME_STEP`` resets the envs that ended.

    * ``NEXT_STEP`` (the default): the envs that ended at the previous call are reset by this
      one; their action is ignored and they return their first observation, reward 0,
      terminated = truncated = False.
    * ``SAME_STEP``: an env whose episode ends at this call is reset inside it (its own
      random stream continues, as a single env's ``reset()`` without a seed). Reward,
      terminated and truncated are those of the ending step; the returned observation row
      and the top-level info entries of that env are already the new episode's reset ones;
      ``info["final_obs"]`` (object array (N,), None where no episode ended, mask
      ``info["_final_obs"]``) holds the last observation and ``info["final_info"]`` (the
      step's infos in Gymnasium's vector layout, every key masked to the ended envs, mask
      ``info["_final_info"]``) the last info, as Gymnasium's ``SyncVectorEnv`` builds them.
    * ``DISABLED``: no autoreset. An env whose episode ended is *frozen*: at every further
      call its action is validated (shape, finiteness) but ignored, nothing of it changes
      (state, time, step counter, measurement-noise draws, sensor states), and it returns its
      last observation (the one of its ending step), reward 0.0 and its terminated/truncated
      flags as they were at its ending step; its info rows describe the frozen state (same
      ``"t"`` and ``"state"``), with ``"control"`` 0 (nothing applied) and ``"diverged"``
      False. It stays so until ``reset(options={"reset_mask": mask})`` resets it. A caller
      running several control steps per decision (the batched residual wrapper) can thus
      step the whole batch until every env ended, reading each env's outcome at the call it
      ended (``terminated | truncated`` first true) and ignoring the frozen rows after it.

    ``reset(seed=..., options={"reset_mask": mask})`` (every mode; ``mask`` a bool array
    (N,) with a True entry) resets exactly the masked envs, as Gymnasium's ``SyncVectorEnv``:
    ``seed=None`` continues each masked env's own stream, an int ``s`` seeds masked env i
    with ``s + i``, a list seeds masked env i with ``seed[i]`` (None: continue); the other
    envs are untouched (and, in ``NEXT_STEP``, a masked env that had ended is not reset
    again at the next call). It returns the full observation batch (the other rows as last
    returned) and the reset infos (values for the masked rows, Gymnasium's masks where the
    env's infos use masks).

    Besides the protocol's hooks: ``_reset_masked(mask) -> (obs, infos)``: new episodes for
    the masked envs from their generators ``_rngs[i]`` as they are, the others untouched;
    clears ``_done[mask]`` and sets ``_last_obs``; and the state ``_rngs``, ``_done``,
    ``_bounds`` (the default ``_diverges`` checks the state against it).
    """

    #: the class default; an instance sets its own with :meth:`_set_autoreset_mode`
    autoreset_mode = gym.vector.AutoresetMode.NEXT_STEP
    _frozen = None  # the envs frozen at this call (DISABLED), or None
    _ended = None  # DISABLED: (terminated, truncated) handed out at the last call

    def _set_autoreset_mode(self, mode) -> None:
        """Take ``mode`` (see :func:`set_autoreset_mode`)."""
        set_autoreset_mode(self, mode)

    def _diverges(self, x_new, extra):
        return state_check(x_new, self._bounds, ARRAY)

    def step(self, actions):
        if not self._rngs:
            raise gym.error.ResetNeeded(f"{self.env_id}: call reset() before step()")
        mode = self.autoreset_mode
        if mode is gym.vector.AutoresetMode.NEXT_STEP:
            resetting = self._done.copy()
            frozen = None
        else:
            # SAME_STEP: no env is done here (each was reset in the call it ended);
            # DISABLED: the ended envs stay frozen until a masked reset
            resetting = np.zeros_like(self._done)
            frozen = self._done.copy() if self._done.any() else None
        self._frozen = frozen
        obs, reward, terminated, truncated, infos = protocol_step(
            self, actions, ARRAY, ~self._done, resetting)
        if frozen is not None:  # (reward 0 already: a frozen env is not live)
            obs = np.where(frozen[:, None], self._last_obs, obs)
            terminated = terminated | (frozen & self._ended[0])
            truncated = truncated | (frozen & self._ended[1])
        if mode is gym.vector.AutoresetMode.DISABLED:
            self._ended = (terminated.copy(), truncated.copy())
        self._last_obs = obs.copy()
        self._done = terminated | truncated
        if mode is gym.vector.AutoresetMode.SAME_STEP and self._done.any():
            obs, infos = self._reset_ended(obs, infos)
        return obs, reward, terminated, truncated, infos

    def _reset_ended(self, obs, infos):
        """SAME_STEP: reset the envs that ended at this call; return the observations and the
        infos with their reset rows, ``final_obs`` and ``final_info`` (Gymnasium's layout)."""
        ended = self._done.copy()
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):  # only the envs that ended
            final_obs[i] = obs[i].copy()
        final_info = self.masked_infos(infos, ended)
        obs, reset_infos = self._reset_masked(ended)
        infos = self.merge_infos(infos, reset_infos, ended)
        infos.update(final_obs=final_obs, _final_obs=ended, final_info=final_info, _final_info=ended.copy())
        return obs, infos

    def _masked_reset(self, seed, options):
        """``reset(seed, options={"reset_mask": mask})`` (see the class docstring), or None
        when ``options`` has no ``"reset_mask"``."""
        mask = None if options is None else options.get("reset_mask")
        if mask is None:
            return None
        N = self.num_envs
        if not self._rngs:
            raise gym.error.ResetNeeded(f"{self.env_id}: reset() all envs once before a masked reset")
        mask = np.asarray(mask)
        if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
            raise ValueError(
                f"{self.env_id}: options['reset_mask'] must be a bool array of shape ({N},) with a True entry, "
                f"got {mask!r}"
            )
        seeds = self._seed_list(seed)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = gym.utils.seeding.np_random(seeds[i])[0]
        return self._reset_masked(mask.copy())

    def _seed_list(self, seed) -> list:
        """One seed (or None) per env, Gymnasium's rule: an int ``s`` gives env i ``s + i``."""
        N = self.num_envs
        if seed is None:
            return [None] * N
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(N)]
        seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"{self.env_id}: need {N} seeds, got {len(seeds)}")
        return seeds

    def _seed_streams(self, seed) -> None:
        """The envs' generators at a full reset: a seed starts a new stream, None continues
        the env's own one (a fresh random one before the first reset), as a single env."""
        old = self._rngs if len(self._rngs) == self.num_envs else []
        self._rngs = [
            gym.utils.seeding.np_random(s)[0] if s is not None or not old else old[i]
            for i, s in enumerate(self._seed_list(seed))
        ]

    # ---------------------------------------------- vector infos (Gymnasium's layout)
    @staticmethod
    def _mask(info: dict, key, n: int) -> np.ndarray:
        """The rows of ``info`` that hold ``key``: its ``"_key"`` mask, all (no mask) or none."""
        if key not in info:
            return np.zeros(n, dtype=bool)
        m = info.get(f"_{key}")
        return np.ones(n, dtype=bool) if m is None else np.asarray(m, dtype=bool)

    @staticmethod
    def _is_mask(info: dict, key) -> bool:
        return isinstance(key, str) and key.startswith("_") and key[1:] in info

    @staticmethod
    def _only(value, rows: np.ndarray):
        """``value`` (leading axis N) with the rows outside ``rows`` blank (0, None for objects)."""
        if not isinstance(value, np.ndarray) or value.shape[:1] != rows.shape:
            return value
        out = np.full(value.shape, None, dtype=object) if value.dtype == object else np.zeros_like(value)
        out[rows] = value[rows]
        return out

    @classmethod
    def masked_infos(cls, info: dict, rows: np.ndarray) -> dict:
        """``info`` restricted to ``rows``: every key masked (``"_key"``), nested dicts too;
        keys no row holds are left out (Gymnasium's ``final_info``)."""
        out: dict = {}
        for key, value in info.items():
            if cls._is_mask(info, key):
                continue
            m = rows & cls._mask(info, key, rows.shape[0])
            if not m.any():
                continue
            out[key] = cls.masked_infos(value, m) if isinstance(value, dict) else cls._only(value, m)
            out[f"_{key}"] = m
        return out

    @classmethod
    def merge_infos(cls, a: dict, b: dict, rows: np.ndarray) -> dict:
        """Vector infos with the rows ``rows`` of ``b`` and the other rows of ``a``; a key is
        masked where its rows come from an info without it, unmasked keys stay unmasked."""
        out: dict = {}
        n = rows.shape[0]
        for key in [*a, *(k for k in b if k not in a)]:
            if cls._is_mask(a, key) or cls._is_mask(b, key):
                continue
            m = np.where(rows, cls._mask(b, key, n), cls._mask(a, key, n))
            if not m.any():
                continue
            va, vb = a.get(key), b.get(key)
            if isinstance(va, dict) or isinstance(vb, dict):
                value = cls.merge_infos(va or {}, vb or {}, rows)
            elif key not in b:
                value = cls._only(va, m)
            elif key not in a:
                value = cls._only(vb, m)
            else:
                va, vb = np.asarray(va), np.asarray(vb)
                value = np.where(rows.reshape((n,) + (1,) * (va.ndim - 1)), vb, va)
                if not m.all():
                    value = cls._only(value, m)
            out[key] = value
            if f"_{key}" in a or f"_{key}" in b or not m.all():
                out[f"_{key}"] = m
        return out
