"""An adapter with SB3's ``predict`` signature, so scripted and learned policies share one path."""

from __future__ import annotations

from typing import Any

import numpy as np


class SB3Predictor:
    """Wraps a policy with ``reset()``/``act(obs)`` as an SB3 ``PolicyPredictor``.

    ``predict(obs, state, episode_start, deterministic) -> (action, state)``; an
    ``episode_start`` that is True resets the policy's internal states (all of them for one
    env, the flagged indices for a batched policy). Scripted policies are deterministic, so
    ``deterministic`` is accepted and ignored.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        if episode_start is not None:
            es = np.asarray(episode_start, dtype=bool)
            if getattr(self.policy, "num_envs", None) is None:
                if es.any():
                    self.policy.reset()
            elif es.any():
                self.policy.reset(np.flatnonzero(es))
        obs = np.asarray(observation, dtype=np.float64)
        if getattr(self.policy, "num_envs", None) is None and obs.ndim == 2:
            # an SB3 VecEnv of one env hands a batch of one: act on it and keep the batch axis
            if obs.shape[0] != 1:
                raise ValueError(
                    f"SB3Predictor: a single-env policy got a batch of {obs.shape[0]} observations; "
                    "build it with agents.make_policy(name, vector_env) for batches"
                )
            return self.policy.act(obs[0])[None, :], state
        return self.policy.act(obs), state
