"""Residual RL: an agent learns a correction added to a sliding-mode controller's action.

The agent acts in ``Box(-1, 1, (m,))``; the applied control is
``clip(u_base + scale * clip(a, -1, 1))`` to the actuator limits (:func:`compose`, the one
place the formula is written), where ``u_base`` is the base controller's action on the env's
observation. The base controller runs every control step (its internal states, ESO,
integrators, adaptive gains, evolve exactly as in the baseline: it is called once per control
step, on the same observations), so a zero residual reproduces the baseline's trajectory
bitwise. With ``agent_period = k`` the agent acts every k control steps (its action held,
rewards summed), because the attitude envs run at 1 kHz.

The agent's observation is the env's observation plus, if ``base_action_in_obs``, the base
action normalised by the actuator limits. ``info`` is the base env's info of the last
control step (same keys and instants), plus ``base_action`` (the last u_base applied).

This module is the lowest layer: it never builds a base controller. The registered
``...Residual-v0`` ids are made by ``agents.residual_envs.make_residual_env`` (their entry
point, a string in :mod:`smc_gym.registration`), which builds the base policy from its
registry name and passes it to :class:`ResidualSMC`. The same formula and hold, seen from the
policy side (a residual run acting on the plain env), are :class:`HeldResidual`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from smc_gym.errors import InvalidActionError


def residual_delta(a: Any, scale: Any) -> np.ndarray:
    """The correction ``scale * clip(a, -1, 1)`` (float64) of agent action(s) ``a``, held over
    an agent period; ``a`` of shape (m,) or a batch (N, m), ``scale`` (m,) or a scalar."""
    return scale * np.clip(np.asarray(a).astype(np.float64), -1.0, 1.0)


def apply_residual(u_base: Any, delta: Any, low: Any, high: Any) -> np.ndarray:
    """The applied control ``clip(u_base + delta, low, high)`` (``minimum(maximum(.))``)."""
    return np.minimum(np.maximum(u_base + delta, low), high)


def compose(u_base: Any, a: Any, scale: Any, low: Any, high: Any) -> np.ndarray:
    """The residual composition ``clip(u_base + scale * clip(a, -1, 1), low, high)``: the
    control applied for base action ``u_base`` and agent action ``a`` (float64, same floats
    as :func:`apply_residual` of :func:`residual_delta`)."""
    return apply_residual(u_base, residual_delta(a, scale), low, high)


class HeldResidual:
    """The agent-period hold on the policy side: a residual run acting on the plain env.

    Exactly :class:`ResidualSMC`'s timing: counting the control steps ``k`` since reset, the
    agent acts when ``k % period == 0`` and its correction (:func:`residual_delta`) is held in
    between; the control is :func:`apply_residual`. Single (``num_envs=None``) or batched, one
    counter per env (``reset(indices)`` restarts some).
    """

    def __init__(self, scale: Any, low: Any, high: Any, period: int, num_envs: int | None = None) -> None:
        self.scale, self.low, self.high = scale, low, high
        self.period = int(period)
        self.num_envs = num_envs
        self.reset()

    def reset(self, indices: Any = None) -> None:
        if indices is None or self.num_envs is None:
            self.k: Any = 0 if self.num_envs is None else np.zeros(self.num_envs, dtype=np.int64)
            self.delta: np.ndarray | None = None
        else:
            self.k[indices] = 0

    def control(self, u_base: np.ndarray, agent: Any) -> np.ndarray:
        """The control of this control step. ``agent(mask)`` returns the agent action(s), called
        only on agent steps: single, ``mask`` is None; batched, the envs whose agent acts."""
        if self.num_envs is None:
            if self.k % self.period == 0 or self.delta is None:
                self.delta = residual_delta(agent(None), self.scale)
        else:
            new = self.k % self.period == 0
            if self.delta is None:
                self.delta = np.zeros_like(u_base)
                new[:] = True
            if new.any():
                self.delta[new] = residual_delta(agent(new), self.scale)
        self.k += 1
        return apply_residual(u_base, self.delta, self.low, self.high)


class ResidualSMC(gym.Wrapper):
    """Residual-RL env card: an agent corrects a sliding-mode controller (``...Residual-v0`` ids).

    ``help(env.unwrapped)`` is the plain env's card (plant, units, scenario, reward, info);
    this wrapper changes only what the agent sees and commands:

    * **Observation**: the plain env's observation, then (``base_action_in_obs``, default) the
      base action ``u_base / action_high`` (m entries, in [-1, 1] inside the actuator box).
    * **Action**: ``Box(-1, 1, (m,))``, the residual ``a``; the control applied is
      ``clip(u_base + scale * clip(a, -1, 1), low, high)`` (:func:`compose`), in the plain
      env's physical unit (N, N m, ...).
    * **Base**: ``base_policy``, any object with ``reset()`` and ``act(obs)`` built for ``env``,
      called on every control step (a zero residual is the baseline, bitwise). The registered
      ids build it from a policy name, ``base=`` (``base_kwargs=`` its gains).
    * **Scale**: ``scale`` per action entry, in the action's physical unit; a scalar applies to
      every entry, a vector whose length divides the action's (one vessel of the stacked USV
      view) is tiled.
    * **Period**: ``agent_period`` control steps per agent step (k >= 1): the residual is held,
      the rewards summed, ``info`` is the last control step's plus ``base_action``.

    Defaults of the registered ids (``smc_gym.registration.RESIDUAL_ENVS``; every kwarg of the
    plain env passes through ``gym.make``, and ``base=``, ``base_kwargs=``, ``scale=``,
    ``agent_period=``, ``base_action_in_obs=`` override these):

    ==================================  ========================  ======================  ======
    id (``smc_gym/...``)                base                      scale                   period
    ==================================  ========================  ======================  ======
    ``CartPoleResidual-v0``             ``cartpole/ftsmc_sta``    5 N                     1
    ``QTRAttitudeResidual-v0``          ``qtr/lfntsm_eso``        2 N m per axis          10
    ``QuanserHover3DOFResidual-v0``     ``hover/mstw``            0.2 N m per axis        10
    ``USVFormationResidual-v0``         ``usv/asofntsmc``         200 N, 200 N, 50 N m    1
    ==================================  ========================  ======================  ======

    (per follower for the USV; the QTR and hover envs run at 1 kHz, hence the period 10.)

    Args:
        env: an smc_gym single-agent env (physical action Box).
        base_policy: a policy with ``reset()`` and ``act(obs)`` built for ``env``.
        scale: residual scale per action entry (see above).
        agent_period: control steps per agent step (k >= 1).
        base_action_in_obs: append u_base / action_high to the agent's observation.
    """

    def __init__(
        self,
        env: gym.Env,
        base_policy: Any,
        scale: Any = 1.0,
        agent_period: int = 1,
        base_action_in_obs: bool = True,
    ) -> None:
        super().__init__(env)
        box = env.action_space
        if not isinstance(box, spaces.Box) or not np.all(np.isfinite(box.high)):
            raise TypeError("ResidualSMC needs a finite Box action space")
        m = box.shape[0]
        scale = np.atleast_1d(np.asarray(scale, dtype=np.float64))
        if scale.size not in (1, m) and m % scale.size == 0:
            scale = np.tile(scale, m // scale.size)  # a per-vessel scale, tiled over the followers
        self.scale = np.broadcast_to(scale, (m,)).copy()
        if not np.all(np.isfinite(self.scale)) or np.any(self.scale < 0):
            raise ValueError(f"ResidualSMC: scale must be finite and >= 0, got {scale!r}")
        if int(agent_period) != agent_period or agent_period < 1:
            raise ValueError(f"ResidualSMC: agent_period must be an integer >= 1, got {agent_period!r}")
        self.agent_period = int(agent_period)
        self.base_policy = base_policy
        self.base_action_in_obs = bool(base_action_in_obs)
        self._low, self._high = box.low.astype(np.float64), box.high.astype(np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        obs_box = env.observation_space
        if self.base_action_in_obs:
            n = obs_box.shape[0] + m
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        else:
            self.observation_space = obs_box
        self._u_base: np.ndarray | None = None
        self._obs: np.ndarray | None = None

    def _agent_obs(self, obs: np.ndarray) -> np.ndarray:
        if not self.base_action_in_obs:
            return obs
        return np.concatenate([obs, self._u_base / self._high])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base_policy.reset()
        self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
        self._obs = obs
        return self._agent_obs(obs), info

    def step(self, action):
        if self._u_base is None:
            raise gym.error.ResetNeeded("ResidualSMC: call reset() before step()")
        a = np.asarray(action)
        if a.dtype.kind not in "iuf" or a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            raise InvalidActionError(
                f"ResidualSMC({self.env.unwrapped.spec.id if self.env.unwrapped.spec else self.env}): "
                f"residual action must be a finite real array of shape {self.action_space.shape} in [-1, 1], got {action!r}"
            )
        delta = residual_delta(a, self.scale)
        total = 0.0
        for _ in range(self.agent_period):
            u = apply_residual(self._u_base, delta, self._low, self._high)
            obs, r, terminated, truncated, info = self.env.step(u)
            total += float(r)
            info["base_action"] = self._u_base.copy()
            self._obs = obs
            self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
            if terminated or truncated:
                break
        return self._agent_obs(obs), total, terminated, truncated, info

