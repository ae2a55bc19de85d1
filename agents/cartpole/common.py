"""What every cart-pole controller shares: the observation layout and the nominal model."""

from __future__ import annotations

import dataclasses
from typing import Any

from agents.base import ComponentPolicy
from smc_gym.dynamics import cartpole as cp
from smc_gym.errors import check_keys

# observation layout of smc_gym/CartPole-v0
THETA, THETADOT, THETA_D, THETADOT_D, THETADDOT_D = 0, 1, 4, 5, 6


class CartPolePolicy(ComponentPolicy):
    """Base: reads e, edot, the reference acceleration, and the nominal f0, g0."""

    gains_cls: type = object

    @classmethod
    def build(cls, env: Any, **kwargs: Any):
        allowed = [f.name for f in dataclasses.fields(cls.gains_cls)]
        check_keys(kwargs, allowed, f"make_policy({cls.name!r})")
        return cls(env, cls.gains_cls(**kwargs))

    def __init__(self, env: Any, gains: Any) -> None:
        super().__init__(env, gains)
        if not isinstance(self.nominal, cp.CartPoleParams):
            raise TypeError(f"{self.name} needs an smc_gym cart-pole env, got nominal {self.nominal!r}")

    def errors(self, o, xp):
        """e, edot (rad, rad/s), thetaddot_d (rad/s^2), f0, g0 at the measured state."""
        th, thd = o[THETA], o[THETADOT]
        p = self.nominal
        return (
            th - o[THETA_D],
            thd - o[THETADOT_D],
            o[THETADDOT_D],
            cp.f0(th, thd, p, xp),
            cp.g0(th, p, xp),
        )
