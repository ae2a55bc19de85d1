"""Entry point of the registered ``smc_gym/...Residual-v0`` ids (``agents.residual_envs:make_residual_env``).

:mod:`smc_gym.registration` registers the residual ids with this function's path as a string,
so Gymnasium imports it only when such an id is made, and smc_gym never imports agents. Here
the base policy is built from its registry name (:func:`agents.registry.make_policy`) and
handed, ready, to :class:`smc_gym.wrappers.ResidualSMC` (whose docstring is the residual ids'
env card).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from agents.registry import make_policy
from smc_gym.wrappers.residual import ResidualSMC


def make_residual_env(
    env_id: str,
    base: str,
    scale: Any,
    agent_period: int = 1,
    base_action_in_obs: bool = True,
    base_kwargs: dict | None = None,
    **env_kwargs: Any,
) -> ResidualSMC:
    """``gym.make(env_id, **env_kwargs)`` wrapped in :class:`ResidualSMC` around the policy ``base``.

    ``base`` is a registered policy name (e.g. ``"cartpole/gftsmc"``) built for the plain env
    with ``base_kwargs`` (its gains); ``scale``, ``agent_period``, ``base_action_in_obs`` are
    the wrapper's; every other keyword is passed to the plain env (``scenario=``,
    ``disturbance_scale=``, ...). The registered ids supply ``env_id``, ``base``, ``scale`` and
    ``agent_period`` from ``smc_gym.registration.RESIDUAL_ENVS``.
    """
    env = gym.make(env_id, **env_kwargs)
    policy = make_policy(base, env, **(base_kwargs or {}))
    return ResidualSMC(env, policy, scale=scale, agent_period=agent_period, base_action_in_obs=base_action_in_obs)
