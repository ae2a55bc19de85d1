"""Nonsingular fast terminal SMC of ref. [39] as used in the paper Example 2
(docs/usv.md#method-of-ref-39) [A].

Restored to the standard nonsingular terminal form on the generalized error (first-order
SMC: sgn appears directly in tau, hence the chatter the paper contrasts)::

    s      = z + (1/beta) sig(zdot)^(p/q)
    taubar = M_eta [ sum_j w_ij a_j - beta (q/p) sig(zdot)^(2 - p/q) - K_s sgn(s) ] + N
    tau    = clip(R^T taubar)

p = 2.4, q = 3, beta = 2 [P]. The printed switching gain uses the true disturbance (an
oracle); it is replaced by the constant K_s = (1.5, 1.5, 0.8) [C]. ``expo`` overrides the
exponent p/q (e.g. q/p = 1.25, the standard finite-time form) [C]. No internal state.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.usv.common import USVPolicy
from smc_gym.backend import sig
from smc_gym.dynamics import usv as dyn


@dataclass(frozen=True)
class NFTSMC39Gains:
    p: float = 2.4  # [P]
    q: float = 3.0  # [P]
    beta: float = 2.0  # [P]
    K_s: tuple[float, float, float] = (1.5, 1.5, 0.8)  # constant switching gain (m/s^2, m/s^2, rad/s^2) [C]
    expo: float | None = None  # exponent of zdot in s; None: p/q [C]


class NFTSMC39(USVPolicy):
    name = "usv/nftsmc39"
    gains_cls = NFTSMC39Gains

    def law(self, o, st, xp):
        g, p = self.gains, self.p
        e = g.p / g.q if g.expo is None else g.expo
        eta, etad, a, slots, _ = self.parse(o)
        z, zd, _, sa = self.generalized_errors(eta, etad, a, slots)
        s = [z[c] + sig(zd[c], e, xp) / g.beta for c in range(3)]
        inner = [sa[c] - (g.beta / e) * sig(zd[c], 2.0 - e, xp) - g.K_s[c] * xp.sign(s[c]) for c in range(3)]
        psi = eta[2]
        cs, sn = xp.cos(psi), xp.sin(psi)
        nu = dyn.rot_t(cs, sn, etad)
        N = dyn.n_eta(p, cs, sn, nu)
        m = dyn.m_eta_mul(p, cs, sn, inner)
        body = dyn.rot_t(cs, sn, [m[c] + N[c] for c in range(3)])
        tmax = self.tau_max
        return [xp.clip(body[c], -tmax[c], tmax[c]) for c in range(3)], st
