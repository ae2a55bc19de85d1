"""Super-twisting (STW), the paper's comparison: eq. 13 with sigma1 = 1/2, hence sigma2 = 0.

    Gamma = J Psi(Theta_m) [ -psi_nom - k1 |s|^(1/2) sign(s) - k2 int sign(s) ]

Same gains and Lambda as MSTW (paper Table 2). The paper's inline formula ``u = k1 |s|^(1/2)
sign(s) - k2 int sign(s)`` drops the leading minus and psi_nom; it is read as shorthand for
eq. 13 (docs/hover.md#controllers). Note: eq. 14 with sigma1 = 1/2 needs k2 > 5.0 / 5.22 / 4.87, so
the roll and pitch gains violate it although the paper says they satisfy it
(docs/hover.md#open-questions).
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.hover.common import HoverSTWPolicy


@dataclass(frozen=True)
class STWGains:
    k1: tuple[float, float, float] = (6.0, 5.0, 7.0)  # (roll, pitch, yaw)
    k2: tuple[float, float, float] = (4.0, 4.2, 5.0)
    lam: tuple[float, float, float] = (1.5, 1.7, 3.5)  # surface slopes Lambda (1/s)


class STW(HoverSTWPolicy):
    name = "hover/stw"
    gains_cls = STWGains

    def exponents(self):
        return 0.5, 0.0  # sig(s)^0 = sign(s) directly

    def batch_kernel(self):
        # numpy computes the batch's |s| ** 0.5 as sqrt, the compiled law (like one env) as pow:
        # 1 ulp apart in ~0.1 % of the values, so a batch keeps the numpy path (its floats recorded)
        return None
