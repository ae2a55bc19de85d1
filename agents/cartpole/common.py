"""What every cart-pole controller shares: the observation layout and the nominal model."""

from __future__ import annotations

from agents.base import ComponentPolicy
from smc_gym.backend import sig
from smc_gym.dynamics import cartpole as cp

# observation layout of smc_gym/CartPole-v0
THETA, THETADOT, THETA_D, THETADOT_D, THETADDOT_D = 0, 1, 4, 5, 6


class CartPolePolicy(ComponentPolicy):
    """Base: reads e, edot, the reference acceleration, and the nominal f0, g0."""

    nominal_cls = cp.CartPoleParams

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

    def terminal_errors(self, o, xp):
        """:meth:`errors` and the :func:`terminal_terms` of the gains: ``(e, ed, rdd, f0, g0,
        r, term, dterm)``, the start of both terminal-surface laws (TSMC, GFTSMC)."""
        e, ed, rdd, f0, g0 = self.errors(o, xp)
        return (e, ed, rdd, f0, g0, *terminal_terms(e, ed, self.gains, xp))


def terminal_terms(e, ed, g, xp):
    """The terminal sliding-surface terms TSMC and GFTSMC share, with r = q/p (gains ``g``:
    beta, p, q, eps_e): ``beta sig(e)^r`` (in s) and its time derivative
    ``beta r |e|^(r-1) edot``, |e| guarded as max(|e|, eps_e) in that factor only [C]."""
    r = g.q / g.p
    ae = xp.maximum(xp.abs(e), g.eps_e)
    return r, g.beta * sig(e, r, xp), g.beta * r * ae ** (r - 1.0) * ed
