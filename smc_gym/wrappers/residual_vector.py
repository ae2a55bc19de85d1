"""Residual RL on a batch: N residual envs over one native smc_gym vector env.

``gym.make_vec("smc_gym/<Plant>Residual-v0", num_envs=N, vectorization_mode="vector_entry_point",
**kwargs)`` builds a :class:`ResidualVectorSMC` (the ids' vector entry point,
``agents.residual_envs:make_residual_vec_env``, builds the batched base controller): the
batched form of :class:`~smc_gym.wrappers.residual.ResidualSMC`, with the same kwargs, spaces
and numbers. Env i, seeded ``seed + i``, equals a single residual env ``gym.make(id, ...)``
reset with ``seed + i`` (and without a seed after each episode end), transition for transition.

Per agent step and env, exactly the single wrapper's rule (:func:`residual_delta` /
:func:`apply_residual`, written once in :mod:`smc_gym.wrappers.residual`): the correction
``scale * clip(a, -1, 1)`` is held for ``agent_period`` control steps, each applying
``clip(u_base + delta, low, high)`` and then calling the batched base policy on the new
observations; the rewards are summed over the control steps the env was alive; an env whose
episode ends at control step j < ``agent_period`` stops there (its outcome, observation and
info are those of step j). The inner vector env runs in Gymnasium's ``DISABLED`` autoreset
mode, whose ended envs stay frozen until a masked reset (:class:`smc_gym.envs.step.BatchStep`),
so the batch can run the period for the envs still alive.

Autoreset, at the agent step (``autoreset_mode=``, ``metadata["autoreset_mode"]``):
``NEXT_STEP`` (default, as every Gymnasium vector env), ``SAME_STEP`` (``final_obs`` /
``final_info`` in Gymnasium's layout; what :class:`train.vec_env.SB3VecEnv` needs) and
``DISABLED`` (an ended env is frozen until ``reset(options={"reset_mask": mask})``). An env
that resets gets a new episode of the inner env and its base controller ``reset(mask)`` for
exactly that env, then the base action on its first observation.

The base policy is batched (``reset(indices)``, ``act(obs)`` on (N, n) observations) and
also has ``act_rows(obs, rows)``: the base action of a batch where only the envs in ``rows``
advance their internal states (a reset env's first base action while the others are mid-episode).
The base is called on every row at every control step; the rows of envs that ended earlier
in the agent step are ignored (their base action is kept, their base states are reset with
the env).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from smc_gym.envs.step import BatchStep, set_autoreset_mode
from smc_gym.wrappers.residual import (
    agent_observation,
    apply_residual,
    check_period,
    check_residual_action,
    residual_delta,
    residual_scale,
    residual_spaces,
)

_merge = BatchStep.merge_infos  # vector infos: rows from one, the others from another
_masked = BatchStep.masked_infos  # vector infos restricted to rows (Gymnasium's final_info)


def _layout(info: dict, n: int) -> tuple | None:
    """The layout of a vector info (its keys in order, each value's dtype and shape, nested
    dicts recursively) when every value is an ``(n, ...)`` array and every ``_key`` mask is
    all true; None otherwise.

    :meth:`BatchStep.merge_infos` of infos of one such layout only picks rows (the result has
    the same layout, masks all true): the row of env i is that of the last info merged in
    for it, whatever the order of the merges."""
    out = []
    for key, value in info.items():
        if isinstance(value, dict):
            sub = _layout(value, n)
            if sub is None:
                return None
            out.append((key, sub))
            continue
        if type(value) is not np.ndarray or value.shape[:1] != (n,):
            return None
        if isinstance(key, str) and key.startswith("_") and key[1:] in info and not (
            value.dtype == np.bool_ and value.all()
        ):
            return None  # a mask with an env off
        out.append((key, value.dtype, value.shape))
    return tuple(out)


class _LastInfos:
    """Each env's inner info of its last control step of an agent step, as vector infos.

    The rule (what the batched residual hands out): env i's rows are those of the last
    control step it was alive at; the envs not alive at the agent step's start (frozen,
    resetting) take those of the first control step at which an env ended, or of the last
    one when none ended; the key layout is that of :meth:`BatchStep.merge_infos` merging each
    control step's info into the previous ones for the envs alive at it, from the first
    control step an env ended at on.

    Merging only where it changes a row gives the same infos, bit for bit, while the control
    steps' infos have one :func:`_layout`: the info of a control step where envs ended is
    merged for those envs only, the last one once at the end (a step without an end costs
    nothing). Another layout (a key or an env's mask missing at some control step, e.g. the
    USV's ``"termination"`` of a diverged env) switches to merging at every control step, as
    the rule states it.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.info: dict | None = None  # the merged infos (None: no env has ended yet)
        self.last: dict | None = None  # the last control step's info
        self.layout: tuple | None = None
        self.every_step = False

    def add(self, step_info: dict, alive: np.ndarray, ended: np.ndarray) -> None:
        """The inner info of a control step; ``alive`` the envs that stepped, ``ended`` those
        of them whose episode ended at it."""
        if self.every_step:
            self.info = _merge(self.info, step_info, alive)
        elif self.info is None:
            if ended.any():
                self.info, self.layout = step_info, _layout(step_info, self.n)
                self.every_step = self.layout is None
        elif _layout(step_info, self.n) != self.layout:  # from here on, the rule literally
            # (self.info's rows of the alive envs are older ones of the one layout: replaced here)
            self.info, self.every_step = _merge(self.info, step_info, alive), True
        elif ended.any():
            self.info = _merge(self.info, step_info, ended)
        self.last = step_info

    def result(self, alive: np.ndarray) -> dict:
        """The infos handed out; ``alive`` the envs still alive after the last control step."""
        if self.info is None:
            return self.last
        if self.every_step or self.last is self.info or not alive.any():
            return self.info
        return _merge(self.info, self.last, alive)


class ResidualVectorSMC(VectorEnv):
    """Residual-RL vector env card: N agents correct a batched sliding-mode controller.

    The batched :class:`~smc_gym.wrappers.residual.ResidualSMC` (its card: what the agent
    observes and commands, the base, the scale, the period; the registered ids' cards are
    ``help(gym.make(id))``); see the module docstring for the exact step.

    * **Observation** ``(N, n [+ m])``: row i is env i's agent observation, the plain
      observation then (``base_action_in_obs``) ``u_base / action_high``.
    * **Action** ``(N, m)`` in [-1, 1]: row i is env i's residual; a wrong shape, a
      non-real or non-finite entry raise ``InvalidActionError`` (a ``ValueError``).
    * **Reward** (N,): the plain rewards summed over the control steps each env was alive.
    * **Info**: the inner env's info arrays of each env's last control step of the agent step
      (after a reset: its reset info), plus ``"base_action"`` (N, m) (the base action of that
      control step, in the action's unit; mask ``"_base_action"``: the envs that stepped).

    Args:
        env: a native smc_gym vector env (``SMCVectorEnv``, ``USVFormationVectorEnv``) in
            ``AutoresetMode.DISABLED``.
        base_policy: batched policy for ``env`` with ``reset(indices)``, ``act(obs)``,
            ``act_rows(obs, rows)``.
        scale: residual scale per action entry (action's unit; as the single wrapper).
        agent_period: control steps per agent step (k >= 1).
        base_action_in_obs: append u_base / action_high to the agent's observation.
        autoreset_mode: this env's autoreset mode (``AutoresetMode`` or its value).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        env: VectorEnv,
        base_policy: Any,
        scale: Any = 1.0,
        agent_period: int = 1,
        base_action_in_obs: bool = True,
        autoreset_mode: Any = AutoresetMode.NEXT_STEP,
    ) -> None:
        who = "ResidualVectorSMC"
        self.env_id = f"{who}({getattr(env, 'env_id', type(env).__name__)})"
        inner = (getattr(env, "metadata", None) or {}).get("autoreset_mode")
        if inner is not AutoresetMode.DISABLED:
            raise ValueError(
                f"{self.env_id}: the inner vector env must be in AutoresetMode.DISABLED (its ended envs frozen "
                f"until a masked reset), got {inner!r}; build it with gym.make_vec(plain_id, num_envs, "
                f"vectorization_mode='vector_entry_point', autoreset_mode=AutoresetMode.DISABLED)"
            )
        for name in ("reset", "act", "act_rows"):
            if not callable(getattr(base_policy, name, None)):
                raise TypeError(
                    f"{self.env_id}: base_policy needs reset(indices), act(obs) and act_rows(obs, rows) "
                    f"(a batched policy; see agents.residual_envs.RowPolicy); {type(base_policy).__name__} has no {name}()"
                )
        set_autoreset_mode(self, autoreset_mode)  # the vector envs' one rule for the mode
        self.env = env
        self.num_envs = N = int(env.num_envs)
        self.single_action_space, self.single_observation_space, self._low, self._high = residual_spaces(
            env.single_observation_space, env.single_action_space, base_action_in_obs, who)
        self.action_space = batch_space(self.single_action_space, N)
        self.observation_space = batch_space(self.single_observation_space, N)
        self.scale = residual_scale(scale, self._high.shape[0], who)
        self.agent_period = check_period(agent_period, who)
        self.base_policy = base_policy
        self.base_action_in_obs = bool(base_action_in_obs)
        self._u_base: np.ndarray | None = None

    def _agent_obs(self) -> np.ndarray:
        return agent_observation(self._obs, self._u_base, self._high, self.base_action_in_obs)

    # -------------------------------------------------------------------------- reset
    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every env (``seed``: an int seeds env i with ``seed + i``, a list per env, None
        continues each env's stream), or only ``options["reset_mask"]``'s envs (the others
        untouched); the base controller is reset for exactly those envs."""
        mask = None if options is None else options.get("reset_mask")
        if mask is None:
            obs, info = self.env.reset(seed=seed, options=options)
            self.base_policy.reset()
            self._obs = obs
            self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
            self._done = np.zeros(self.num_envs, dtype=bool)
            self._ended = (self._done.copy(), self._done.copy())
            return self._agent_obs(), info
        if self._u_base is None:
            raise gym.error.ResetNeeded(f"{self.env_id}: reset() all envs once before a masked reset")
        info = self._reset_rows(mask, seed, options)
        return self._agent_obs(), info

    def _reset_rows(self, mask: Any, seed: Any = None, options: dict | None = None) -> dict:
        """New episodes for the envs in ``mask`` (inner masked reset: it checks the mask), their
        base states reset and their first base actions; returns the inner reset infos."""
        obs, info = self.env.reset(seed=seed, options={**(options or {}), "reset_mask": mask})
        rows = np.asarray(mask, dtype=bool)
        self.base_policy.reset(rows)
        self._obs = np.where(rows[:, None], obs, self._obs)
        u0 = np.asarray(self.base_policy.act_rows(self._obs, rows), dtype=np.float64)
        self._u_base = np.where(rows[:, None], u0, self._u_base)
        self._done = self._done & ~rows
        return info

    # --------------------------------------------------------------------------- step
    def step(self, actions):
        if self._u_base is None:
            raise gym.error.ResetNeeded(f"{self.env_id}: call reset() before step()")
        a = check_residual_action(actions, (self.num_envs, *self.single_action_space.shape), self.env_id)
        delta = residual_delta(a, self.scale)
        N, mode = self.num_envs, self.autoreset_mode
        pending = self._done.copy()  # ended at an earlier call: reset now (NEXT_STEP) or frozen
        frozen = pending if mode is AutoresetMode.DISABLED else np.zeros(N, dtype=bool)
        alive = ~pending
        stepped = np.zeros(N, dtype=bool)
        total = np.zeros(N)
        terminated, truncated = self._ended[0] & frozen, self._ended[1] & frozen  # kept while frozen
        base_action = np.zeros_like(self._u_base)
        infos = _LastInfos(N)
        for j in range(self.agent_period):
            if j and not alive.any():
                break  # every env ended in this agent step (a first call steps the frozen ones: info)
            u = apply_residual(self._u_base, delta, self._low, self._high)
            obs, r, te, tr, step_info = self.env.step(u)
            col = alive[:, None]
            total = total + np.where(alive, r, 0.0)
            terminated = np.where(alive, te, terminated)
            truncated = np.where(alive, tr, truncated)
            base_action = np.where(col, self._u_base, base_action)
            ends = te | tr
            infos.add(step_info, alive, alive & ends)
            self._obs = np.where(col, obs, self._obs)
            u_next = np.asarray(self.base_policy.act(self._obs), dtype=np.float64)
            self._u_base = np.where(col, u_next, self._u_base)
            stepped |= alive
            alive = alive & ~ends
        info = infos.result(alive)
        info["base_action"] = base_action
        if not stepped.all():
            info["_base_action"] = stepped
        ended = (terminated | truncated) & ~frozen  # at this call
        if mode is AutoresetMode.DISABLED:
            self._done = frozen | ended
            self._ended = (terminated.copy(), truncated.copy())
            return self._agent_obs(), total, terminated, truncated, info
        if mode is AutoresetMode.NEXT_STEP:
            if pending.any():  # their action ignored: a new episode, reward 0, not ended
                info = _merge(info, self._reset_rows(pending), pending)
            self._done = ended
            return self._agent_obs(), total, terminated, truncated, info
        # SAME_STEP: the envs that ended are reset now; their last observation and info as final_*
        if ended.any():
            final_obs = np.full(N, None, dtype=object)
            last = self._agent_obs()
            for i in np.flatnonzero(ended):
                final_obs[i] = last[i].copy()
            final_info = _masked(info, ended)
            info = _merge(info, self._reset_rows(ended), ended)
            info.update(final_obs=final_obs, _final_obs=ended, final_info=final_info, _final_info=ended.copy())
        self._done = np.zeros(N, dtype=bool)
        return self._agent_obs(), total, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close(**kwargs)
