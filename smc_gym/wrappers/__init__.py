"""Wrappers users need: the residual-RL wrapper around a sliding-mode baseline, single
(:class:`ResidualSMC`) and batched (:class:`ResidualVectorSMC`), and the one residual
composition (:func:`compose`, :func:`residual_delta`, :func:`apply_residual`,
:class:`HeldResidual`) every residual path uses.

The registered ``...Residual-v0`` ids are made by ``agents.residual_envs.make_residual_env``
and, batched, ``agents.residual_envs.make_residual_vec_env`` (smc_gym never imports the
controllers)."""

from smc_gym.wrappers.residual import (
    HeldResidual,
    ResidualSMC,
    apply_residual,
    compose,
    residual_delta,
)
from smc_gym.wrappers.residual_vector import ResidualVectorSMC

__all__ = ["HeldResidual", "ResidualSMC", "ResidualVectorSMC", "apply_residual", "compose", "residual_delta"]
