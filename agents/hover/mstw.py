"""Modified super-twisting (MSTW), the paper's proposal: eq. 13 with 1/2 < sigma1 < 1.

    Gamma = J Psi(Theta_m) [ -psi_nom - k1 sig(s)^sigma1 - k2 int sig(s)^sigma2 ],  sigma2 = 2 sigma1 - 1

Gains of paper Table 2 (sigma1 = 0.8, sigma2 = 0.6). The law and the shared parts are in
:mod:`agents.hover.common`. Gain condition (eq. 14 as printed, h_max = 1.5): k2 > h_max^2
(k1^2 + 4) / (sigma1 k1^2), i.e. 3.125 / 3.26 / 3.04, satisfied.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.hover.common import HoverSTWPolicy
from smc_gym.errors import ConfigError


@dataclass(frozen=True)
class MSTWGains:
    k1: tuple[float, float, float] = (6.0, 5.0, 7.0)  # (roll, pitch, yaw)
    k2: tuple[float, float, float] = (4.0, 4.2, 5.0)
    lam: tuple[float, float, float] = (1.5, 1.7, 3.5)  # surface slopes Lambda (1/s)
    sigma1: float = 0.8  # 1/2 < sigma1 < 1; sigma2 = 2 sigma1 - 1


class MSTW(HoverSTWPolicy):
    name = "hover/mstw"
    gains_cls = MSTWGains

    def __init__(self, env, gains: MSTWGains) -> None:
        if not 0.5 < gains.sigma1 < 1.0:
            raise ConfigError(f"{self.name}: sigma1 must satisfy 1/2 < sigma1 < 1, got {gains.sigma1!r} (sigma1 = 1/2 is hover/stw)")
        super().__init__(env, gains)

    def exponents(self):
        s1 = float(self.gains.sigma1)
        return s1, 2.0 * s1 - 1.0
