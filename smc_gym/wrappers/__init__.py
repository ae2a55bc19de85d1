"""Wrappers users need: the residual-RL wrapper around a sliding-mode baseline, and the one
residual composition (:func:`compose`, :func:`residual_delta`, :func:`apply_residual`,
:class:`HeldResidual`) every residual path uses.

The registered ``...Residual-v0`` ids are made by ``agents.residual_envs.make_residual_env``
(smc_gym never imports the controllers)."""

from smc_gym.wrappers.residual import (
    HeldResidual,
    ResidualSMC,
    apply_residual,
    compose,
    residual_delta,
)

__all__ = ["HeldResidual", "ResidualSMC", "apply_residual", "compose", "residual_delta"]
