"""PettingZoo-style module of the USV formation env (``from smc_gym.envs import usv_formation_v0``).

* ``parallel_env(**kwargs)`` / ``raw_env(**kwargs)``: the parallel-native env
  (:class:`~smc_gym.envs.usv_formation.USVFormationParallelEnv`, unwrapped);
* ``env(**kwargs)``: its AEC view, ``parallel_to_aec`` plus ``OrderEnforcingWrapper``.

The env card is the docstring of :class:`~smc_gym.envs.usv_formation.USVFormationParallelEnv`.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from smc_gym.envs.usv_formation import USVFormationParallelEnv

__all__ = ["USVFormationParallelEnv", "env", "parallel_env", "raw_env"]


def raw_env(**kwargs: Any) -> USVFormationParallelEnv:
    """The unwrapped parallel env (see the env card)."""
    return USVFormationParallelEnv(**kwargs)


def parallel_env(**kwargs: Any) -> USVFormationParallelEnv:
    """The parallel env (parallel-native, so the same object as :func:`raw_env`)."""
    return raw_env(**kwargs)


def env(**kwargs: Any):
    """The AEC view: ``OrderEnforcingWrapper(parallel_to_aec(parallel_env(**kwargs)))``."""
    e = parallel_to_aec(raw_env(**kwargs))
    return wrappers.OrderEnforcingWrapper(e)
