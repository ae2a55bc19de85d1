"""Wrappers users need: the residual-RL wrapper around a sliding-mode baseline."""

from smc_gym.wrappers.residual import ResidualSMC, make_residual_env

__all__ = ["ResidualSMC", "make_residual_env"]
