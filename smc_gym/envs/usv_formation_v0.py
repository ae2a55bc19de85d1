"""PettingZoo-style module of the USV formation env (``from smc_gym.envs import usv_formation_v0``).

* ``parallel_env(**kwargs)`` / ``raw_env(**kwargs)``: the parallel-native env
  (:class:`~smc_gym.envs.usv_formation.USVFormationParallelEnv`, unwrapped);
* ``env(**kwargs)``: its AEC view, ``parallel_to_aec`` plus ``OrderEnforcingWrapper``.

Both take the same keyword arguments, PettingZoo's ``max_cycles`` among them (every agent is
truncated after that many steps, or at the scenario's duration if that comes first), so
``pettingzoo.test``'s ``parallel_api_test``, ``api_test``, ``parallel_seed_test``,
``seed_test``, ``max_cycles_test`` (on this module) and ``render_test`` all apply
(``tests/test_pettingzoo_suite.py``).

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
