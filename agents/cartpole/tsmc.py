"""Terminal sliding-mode control, "nominal TSC" of the paper Sec. II (docs/cartpole.md#tsmc).

    s = edot + beta sig(e)^(q/p)
    u = -(1/g0) [ f0 - thetaddot_d + beta (q/p) |e|^(q/p - 1) edot + (l_d + gamma) sign(s) ]

The paper writes f, g (eq. 5); these contain the unknown parts, so the nominal f0, g0 are
used (docs/cartpole.md#controllers-use-the-nominal-model, reconstructed). Singularity guard [C]: in
the factor |e|^(q/p-1) only, |e| is replaced by max(|e|, eps_e), eps_e = 1e-6 (caps the factor at
~52); e itself is unchanged in s.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.cartpole.common import CartPolePolicy


@dataclass(frozen=True)
class TSMCGains:
    beta: float = 1.0
    p: int = 7
    q: int = 5
    l_d: float = 1.1  # disturbance bound (rad/s^2)
    gamma: float = 5.0  # reaching margin (rad/s^2)
    eps_e: float = 1e-6  # singularity guard (rad) [C]


class TSMC(CartPolePolicy):
    name = "cartpole/tsmc"
    gains_cls = TSMCGains

    def law(self, o, s, xp):
        e, ed, rdd, f0, g0, _, term, dterm = self.terminal_errors(o, xp)
        sv = ed + term
        nu = f0 - rdd + dterm + (self.gains.l_d + self.gains.gamma) * xp.sign(sv)
        return [-nu / g0], s
