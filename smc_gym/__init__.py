"""smc-gym: Gymnasium environments from sliding-mode control papers.

Importing the package registers every env id (``smc_gym/CartPole-v0``,
``smc_gym/QTRAttitude-v0``, ``smc_gym/QuanserHover3DOF-v0``, ``smc_gym/USVFormation-v0`` and
their ``...Residual-v0`` ids); the PettingZoo USV env is ``smc_gym.envs.usv_formation_v0``.
"""

from smc_gym.registration import ENVS, RESIDUAL_ENVS, register_all

__version__ = "0.1.0"

register_all()

__all__ = ["ENVS", "RESIDUAL_ENVS", "__version__"]
