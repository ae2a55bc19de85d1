"""Residual RL: an agent learns a correction added to a sliding-mode controller's action.

The agent acts in ``Box(-1, 1, (m,))``; the applied control is
``clip(u_base + scale * a)`` to the actuator limits, where ``u_base`` is the base controller's
action on the env's observation. The base controller runs every control step (its internal
states, ESO, integrators, adaptive gains, evolve exactly as in the baseline: it is called
once per control step, on the same observations), so a zero residual reproduces the
baseline's trajectory bitwise. With ``agent_period = k`` the agent acts every k control steps
(its action held, rewards summed), because the attitude envs run at 1 kHz.

The agent's observation is the env's observation plus, if ``base_action_in_obs``, the base
action normalised by the actuator limits. ``info`` is the base env's info of the last
control step (same keys and instants), plus ``base_action`` (the last u_base applied).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from smc_gym.errors import InvalidActionError


class ResidualSMC(gym.Wrapper):
    """Residual-RL wrapper; see the module docstring.

    Args:
        env: an smc_gym single-agent env (physical action Box).
        base_policy: a policy with ``reset()`` and ``act(obs)`` built for ``env``.
        scale: residual scale per action entry, in the action's physical unit (N, N m, ...);
            a scalar applies to every entry, and a vector whose length divides the action's
            (one vessel of the stacked USV view) is tiled.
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
        delta = self.scale * np.clip(a.astype(np.float64), -1.0, 1.0)
        total = 0.0
        for _ in range(self.agent_period):
            u = np.minimum(np.maximum(self._u_base + delta, self._low), self._high)
            obs, r, terminated, truncated, info = self.env.step(u)
            total += float(r)
            info["base_action"] = self._u_base.copy()
            self._obs = obs
            self._u_base = np.asarray(self.base_policy.act(obs), dtype=np.float64)
            if terminated or truncated:
                break
        return self._agent_obs(obs), total, terminated, truncated, info


def make_residual_env(
    env_id: str,
    base: str,
    scale: Any,
    agent_period: int = 1,
    base_action_in_obs: bool = True,
    base_kwargs: dict | None = None,
    **env_kwargs: Any,
) -> ResidualSMC:
    """Entry point of the ``...Residual-v0`` ids: ``gym.make(base id, **env_kwargs)`` + base policy.

    ``base`` is a registered policy name (e.g. ``"cartpole/gftsmc"``); every other keyword is
    passed to the base env (``scenario=``, ``disturbance_scale=``, ...).
    """
    import agents  # lazy: importing smc_gym never imports the controllers

    env = gym.make(env_id, **env_kwargs)
    policy = agents.make_policy(base, env, **(base_kwargs or {}))
    return ResidualSMC(env, policy, scale=scale, agent_period=agent_period, base_action_in_obs=base_action_in_obs)
