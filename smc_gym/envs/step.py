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


class BatchStep:
    """The protocol's control flow for a batch of N envs (``ARRAY``), written once.

    Used by :class:`~smc_gym.envs.vector.SMCVectorEnv` and
    :class:`~smc_gym.envs.usv_vector.USVFormationVectorEnv`. Gymnasium's ``NEXT_STEP``
    autoreset: the envs that ended at the previous call (``_done``) are reset by this one.
    Hooks:

    * ``_check(actions) -> a``: validated, clipped (N, m) actions;
    * ``_advance(a, resetting) -> (x_new, extra)``: reset the ``resetting`` envs and
      integrate (in the view's order; the random draws are per env, so the order of
      resets and integration does not change any number);
    * ``_more_checks(x_new, extra, non_finite, beyond) -> (non_finite, beyond)``: checks
      beyond :func:`divergence` of the state (e.g. a measured acceleration);
    * ``_commit(live, bad, x_new, extra)``: take the new state of the envs that did not
      diverge;
    * ``_outputs() -> (obs, reward, task_done, bad_outputs or None)``;
    * ``_step_infos(resetting, diverged, beyond, extra)``;

    and the state ``_rngs``, ``_done``, ``_k``, ``_bounds``, ``max_steps``, ``_last_obs``.
    """

    def _more_checks(self, x_new, extra, non_finite, beyond):
        return non_finite, beyond

    def step(self, actions):
        if not self._rngs:
            raise gym.error.ResetNeeded(f"{self.env_id}: call reset() before step()")
        a = self._check(actions)
        resetting = self._done.copy()
        live = ~resetting
        x_new, extra = self._advance(a, resetting)
        non_finite, beyond = self._more_checks(x_new, extra, *divergence(x_new, self._bounds, ARRAY))
        bad = non_finite | beyond
        self._commit(live, bad, x_new, extra)
        obs, reward, task_done, bad_outputs = self._outputs()
        if bad_outputs is not None:
            bad = bad | bad_outputs
        obs, reward, terminated, truncated, diverged = batch_outcome(
            live, bad, obs, self._last_obs, reward, task_done, self._k, self.max_steps)
        self._last_obs = obs.copy()
        self._done = terminated | truncated
        return obs, reward, terminated, truncated, self._step_infos(resetting, diverged, beyond, extra)
