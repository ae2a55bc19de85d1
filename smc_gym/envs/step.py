"""The step protocol of every smc-gym env, written once over the arithmetic backend.

One control step is, for every env (single plant env :class:`~smc_gym.envs.base.SMCEnv`,
its native vector env :class:`~smc_gym.envs.vector.SMCVectorEnv`, the USV parallel env, its
single-agent view and its vector env)::

    clip the action -> integrate (RK4, sub-steps, ZOH) -> divergence check -> commit
    -> sensors / reference / observation / reward -> task termination -> truncation -> info

The rules of that protocol live here, once, evaluated with a backend ``xp``
(:mod:`smc_gym.backend`): ``SCALAR`` for one env (Python floats and bools, no numpy call on
the hot path), ``ARRAY`` for a batch (``(N,)`` masks; envs that ended or reset this step are
masked out):

* :func:`divergence`: a non-finite state or one beyond the state bounds ends the episode
  (``terminated``, ``info["diverged"]``, ``info["termination"]`` the reason);
* :func:`episode_end`: task termination, then truncation at ``max_steps`` (never both);
* :func:`batch_outcome`: what a batch hands out (last finite observation and reward 0 for
  diverged envs, Gymnasium's ``NEXT_STEP`` autoreset: a resetting env is neither terminated
  nor truncated);
* :class:`EpisodeStep`: the protocol's control flow for one env, shared by ``SMCEnv`` and the
  USV parallel env (its single-agent view calls the parallel env's ``_step``);
* :class:`BatchStep`: the same for a batch, shared by ``SMCVectorEnv`` and the USV vector env.
"""

from __future__ import annotations

import math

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


def episode_end(ok, task_done, k, max_steps: int, xp=SCALAR):
    """``(terminated, truncated)`` after a step: the task's termination where the step is
    ``ok`` (finite, within bounds), divergence (terminated) where it is not; truncation at
    ``max_steps`` unless terminated. ``SCALAR``: bools; ``ARRAY``: (N,) masks."""
    if xp.scalar:
        terminated = bool(task_done) if ok else True
        return terminated, (not terminated) and k >= max_steps
    terminated = (ok & task_done) | ~ok
    return terminated, ok & ~terminated & (k >= max_steps)


def batch_outcome(live, bad, obs, last_obs, reward, task_done, k, max_steps: int):
    """What a batch hands out after a step (``ARRAY``: masks over the envs).

    ``live``: the envs that stepped (not autoresetting this call); ``bad``: those whose step
    diverged (state or outputs non-finite / beyond bounds). Diverged envs return their last
    finite observation, reward 0 and ``terminated``; resetting envs their first observation,
    reward 0, neither terminated nor truncated (Gymnasium's ``NEXT_STEP`` autoreset).
    Returns ``(obs, reward, terminated, truncated, diverged)``.
    """
    diverged = bad & live
    ok = live & ~bad
    obs_out = np.where((ok | ~live)[:, None], obs, last_obs)
    terminated, truncated = episode_end(ok, task_done, k, max_steps, ARRAY)
    return obs_out, np.where(ok, reward, 0.0), terminated & live, truncated, diverged


class EpisodeStep:
    """The protocol's control flow for one env (``SCALAR``), written once.

    Used by :class:`~smc_gym.envs.base.SMCEnv` and
    :class:`~smc_gym.envs.usv_formation.USVFormationParallelEnv`. The env provides the
    plant/task parts as hooks:

    * ``_integrate(t0, u, extra) -> (x_new, reason, extra)``: the new state, the
      :func:`divergence` reason (or None; a compiled stepper checks the same), and what
      :meth:`_commit` needs besides (sensor/actuator states, measurements);
    * ``_diverged_info(u, t1)``: ``info`` of a step whose state diverged (the last finite
      state, the applied control, t1);
    * ``_commit(x_new, u, t1, extra) -> (obs, reward, task_done)``: take the new state and
      return the outputs at t1, or None when they are non-finite (the hook keeps
      ``_last_obs``, the last finite observation);
    * ``_info()``, ``_mark_diverged(info, reason)``, ``_end_episode()``, ``_record()`` (only
      with a ``_history``);

    and the state ``_k``, ``dt``, ``max_steps``, ``_last_obs``, ``_history``,
    ``_diverged_reward``.
    """

    _diverged_reward = 0.0

    @staticmethod
    def _mark_diverged(info: dict, reason: str) -> None:
        info["diverged"] = True
        info["termination"] = reason

    def _protocol_step(self, u, t0, extra=None):
        """One step under the validated, clipped (and actuated) control ``u`` from t0;
        returns ``(obs, reward, terminated, truncated, info)``."""
        x_new, reason, extra = self._integrate(t0, u, extra)
        self._k += 1
        t1 = self._k * self.dt
        if reason is None:
            out = self._commit(x_new, u, t1, extra)
            if out is not None:
                obs, reward, task_done = out
                terminated, truncated = episode_end(True, task_done, self._k, self.max_steps)
                if terminated or truncated:
                    self._end_episode()
                info = self._info()
                if terminated:
                    info["termination"] = "task"
                if self._history is not None:
                    self._record()
                return obs, reward, terminated, truncated, info
            info = self._info()
            reason = NON_FINITE
        else:
            info = self._diverged_info(u, t1)
        # the episode ends here, with the last finite state and observation
        self._end_episode()
        self._mark_diverged(info, reason)
        return self._last_obs.copy(), self._diverged_reward, True, False, info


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


class BatchStep:
    """The protocol's control flow for a batch of N envs (``ARRAY``), written once, with
    Gymnasium 1.x's three autoreset modes (``self.autoreset_mode``, an
    :class:`gymnasium.vector.AutoresetMode`, also ``self.metadata["autoreset_mode"]``).

    Used by :class:`~smc_gym.envs.vector.SMCVectorEnv` and
    :class:`~smc_gym.envs.usv_vector.USVFormationVectorEnv`; ``_done`` (N,) marks the envs
    whose episode ended at the previous call.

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

    Hooks:

    * ``_check(actions) -> a``: validated, clipped (N, m) actions;
    * ``_advance(a, resetting) -> (x_new, extra)``: reset the ``resetting`` envs and
      integrate (in the view's order; the random draws are per env, so the order of
      resets and integration does not change any number);
    * ``_more_checks(x_new, extra, non_finite, beyond) -> (non_finite, beyond)``: checks
      beyond :func:`divergence` of the state (e.g. a measured acceleration);
    * ``_commit(live, bad, x_new, extra)``: take the new state of the envs that did not
      diverge; the envs in ``self._frozen`` (DISABLED, or None) keep everything;
    * ``_outputs() -> (obs, reward, task_done, bad_outputs or None)``;
    * ``_step_infos(idle, diverged, beyond, extra)``: ``idle`` the envs that did not step
      (resetting or frozen);
    * ``_reset_masked(mask) -> (obs, infos)``: new episodes for the masked envs from their
      generators ``_rngs[i]`` as they are, the others untouched; clears ``_done[mask]`` and
      sets ``_last_obs``;

    and the state ``_rngs``, ``_done``, ``_k``, ``_bounds``, ``max_steps``, ``_last_obs``.
    """

    #: the class default; an instance sets its own with :meth:`_set_autoreset_mode`
    autoreset_mode = gym.vector.AutoresetMode.NEXT_STEP
    _frozen = None  # the envs frozen at this call (DISABLED), or None
    _ended = None  # DISABLED: (terminated, truncated) handed out at the last call

    def _set_autoreset_mode(self, mode) -> None:
        """Take ``mode`` (see :func:`set_autoreset_mode`)."""
        set_autoreset_mode(self, mode)

    def _more_checks(self, x_new, extra, non_finite, beyond):
        return non_finite, beyond

    def step(self, actions):
        if not self._rngs:
            raise gym.error.ResetNeeded(f"{self.env_id}: call reset() before step()")
        a = self._check(actions)
        mode = self.autoreset_mode
        if mode is gym.vector.AutoresetMode.NEXT_STEP:
            resetting = self._done.copy()
            live = ~resetting
            idle = resetting
            frozen = None
        else:
            # SAME_STEP: no env is done here (each was reset in the call it ended);
            # DISABLED: the ended envs stay frozen until a masked reset
            resetting = np.zeros_like(self._done)
            idle = self._done.copy()
            live = ~idle
            frozen = idle if idle.any() else None
        self._frozen = frozen
        x_new, extra = self._advance(a, resetting)
        non_finite, beyond = self._more_checks(x_new, extra, *divergence(x_new, self._bounds, ARRAY))
        bad = non_finite | beyond
        self._commit(live, bad, x_new, extra)
        obs, reward, task_done, bad_outputs = self._outputs()
        if bad_outputs is not None:
            bad = bad | bad_outputs
        obs, reward, terminated, truncated, diverged = batch_outcome(
            live, bad, obs, self._last_obs, reward, task_done, self._k, self.max_steps)
        if frozen is not None:  # (reward 0 already: a frozen env is not live)
            obs = np.where(frozen[:, None], self._last_obs, obs)
            terminated = terminated | (frozen & self._ended[0])
            truncated = truncated | (frozen & self._ended[1])
        if mode is gym.vector.AutoresetMode.DISABLED:
            self._ended = (terminated.copy(), truncated.copy())
        self._last_obs = obs.copy()
        self._done = terminated | truncated
        infos = self._step_infos(idle, diverged, beyond, extra)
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
