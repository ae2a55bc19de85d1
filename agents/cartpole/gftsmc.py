"""Global fast terminal sliding-mode control, "fast TSC" of the paper Sec. III
(docs/cartpole.md#gftsmc).

    s = edot + alpha e + beta sig(e)^(q/p)
    u = -(1/g0) [ f0 - thetaddot_d + alpha edot + beta (q/p) |e|^(q/p-1) edot
                  + (alpha/2) s + (beta / 2^(q/p)) sig(s)^(2q/p - 1) + l_d sign(s) ]

so that sdot = -(alpha/2) s - (beta/2^(q/p)) sig(s)^(2q/p-1) - l_d sign(s) + D (eqs. 11-13,
restored). Nominal f0, g0 as for TSMC; the same |e| guard eps_e [C].
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.cartpole.common import CartPolePolicy
from smc_gym.backend import sig


@dataclass(frozen=True)
class GFTSMCGains:
    alpha: float = 1.0
    beta: float = 1.0
    p: int = 7
    q: int = 5
    l_d: float = 1.1  # switching gain = disturbance bound (rad/s^2)
    eps_e: float = 1e-6  # singularity guard (rad) [C]


class GFTSMC(CartPolePolicy):
    name = "cartpole/gftsmc"
    gains_cls = GFTSMCGains

    def law(self, o, s, xp):
        g = self.gains
        e, ed, rdd, f0, g0, r, term, dterm = self.terminal_errors(o, xp)
        sv = ed + g.alpha * e + term
        nu = (
            f0 - rdd + g.alpha * ed + dterm
            + 0.5 * g.alpha * sv + (g.beta / 2.0**r) * sig(sv, 2.0 * r - 1.0, xp) + g.l_d * xp.sign(sv)
        )
        return [-nu / g0], s
