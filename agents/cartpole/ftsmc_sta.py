"""Fast terminal sliding mode with the super-twisting algorithm, the paper Sec. IV
(docs/cartpole.md#ftsmc-sta).

Reconstructed [A] (eqs. 14-21 garbled): an integral fast terminal surface

    s    = edot + I,    Idot = alpha1 sig(e)^lambda1 + alpha2 sig(edot)^lambda2,   I(0) = 0
    u    = -(1/g0) [ f0 - thetaddot_d + alpha1 sig(e)^lambda1 + alpha2 sig(edot)^lambda2 - v ]
    v    = -k1 sig(s)^(1/2) + w,     wdot = -k2 sign(s),   w(0) = 0

so that sdot = psi + v with psi = Delta_f + Delta_g u + d (eq. 19). Every exponent is
positive: the law is nonsingular and u is continuous (the discontinuity sits in wdot).
Each step: u_k from x_k, then I and w advance by explicit Euler with the controller's dt.
Internal states: I (rad/s) and w (rad/s^2).
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.cartpole.common import CartPolePolicy
from smc_gym.backend import sig


@dataclass(frozen=True)
class FTSMCSTAGains:
    alpha1: float = 2.0
    alpha2: float = 1.5  # the seed prints "alpha1 = 1.5" a second time: this is alpha2
    lambda1: float = 0.5
    lambda2: float = 0.5
    k1: float = 5.0
    k2: float = 1.5


class FTSMCSTA(CartPolePolicy):
    name = "cartpole/ftsmc_sta"
    gains_cls = FTSMCSTAGains

    def initial_state(self):
        return [0.0, 0.0]  # I, w

    def law(self, o, s, xp):
        g = self.gains
        I, w = s
        e, ed, rdd, f0, g0 = self.errors(o, xp)
        sv = ed + I
        drift = g.alpha1 * sig(e, g.lambda1, xp) + g.alpha2 * sig(ed, g.lambda2, xp)
        v = -g.k1 * sig(sv, 0.5, xp) + w
        u = -(f0 - rdd + drift - v) / g0
        return [u], [I + self.dt * drift, w - self.dt * g.k2 * xp.sign(sv)]
