"""Scheme 2 (comparison): FNTSM surface + exponential reaching law + ESO
(docs/qtr.md#fntsm-scheme-2).

Per channel, with the ESO-based errors lambda, lambdadot (paper eq. 5 applied to lambda):

    s  = lambda + (1/alpha) sig(lambda)^q + (1/beta) sig(lambdadot)^p
    sdot = -eps1 sign(s) - eps2 s                                                (eq. 10)
    nu = (beta/p) sig(lambdadot)^(2-p) (1 + (q/alpha)|lambda|^(q-1)) + f_hat - xddot_d + sigma_hat
         + eps1 sign(s) + eps2 s
    u  = -g_hat^-1 nu

(the print's "(lambdadot)^(2-p) sgn(lambdadot)" is sig(lambdadot)^(2-p)). Same ESO and the
same beta / eso_xi reconstructions as scheme 1 (docs/qtr.md#fntsm-scheme-2); ``reach_factor`` does
not apply.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

from agents.qtr.common import QTRPolicy, eso_phase, qtr_output
from smc_gym.backend import SCALAR, sig


@dataclass(frozen=True)
class FNTSMESOGains:
    p: float = 1.7
    q: float = 3.0
    alpha: float = 10.0
    beta: float = 0.025  # [reconstructed] = 1/40; printed 40
    eps1: float = 0.8  # switching gain (rad/s^2)
    eps2: float = 2.0  # (1/s)
    rho1: float = 10.0
    rho2: float = 10.0
    rho3: float = 10.0
    eso_xi: float = 0.05  # (s) [reconstructed]; printed 3.0
    variant: str = "reconstructed"  # "paper_literal": beta 40, eso_xi 3


def fntsm_terms(lam, lamd, g: FNTSMESOGains, xp=SCALAR):
    """(s, equivalent term, reaching term eps1 sign(s) + eps2 s) of one channel."""
    s = lam + (1.0 / g.alpha) * sig(lam, g.q, xp) + (1.0 / g.beta) * sig(lamd, g.p, xp)
    eq = (g.beta / g.p) * sig(lamd, 2.0 - g.p, xp) * (1.0 + (g.q / g.alpha) * xp.abs(lam) ** (g.q - 1.0))
    return s, eq, g.eps1 * xp.sign(s) + g.eps2 * s


#: FNTSMESO's channel constants (``_c``), as :func:`fntsm_channel` reads them (a namedtuple made at
#: import, see agents.compiled.as_tuple)
FNTSMConstants = namedtuple("FNTSMConstants", ["ial", "q", "ibe", "p", "bp", "tmp", "qal", "qm1", "e1", "e2"])


def fntsm_law(o, s, c, m, h, ek, xp):
    """Scheme 2, one step: the ESO phase, :func:`fntsm_channel` per channel, the output (agents.qtr.common)."""
    e, (l1, d1, l2, d2, l3, d3) = eso_phase(o, s, m, ek)
    return qtr_output(o, e, fntsm_channel(l1, d1, c, xp), fntsm_channel(l2, d2, c, xp), fntsm_channel(l3, d3, c, xp), m, h)


def fntsm_channel(lam, lamd, c, xp=SCALAR):
    """(nu_smc, s) of one channel (paper eqs. 5, 10; the module docstring): :func:`fntsm_terms`
    with the constants ``c`` (:class:`FNTSMConstants`), lam (rad), lamd (rad/s)."""
    ial, q, ibe, p, bp, tmp, qal, qm1, e1, e2 = c
    a, sd, ad = xp.abs(lam), xp.sign(lamd), xp.abs(lamd)  # sig(lamd, .) = sd * ad**(.)
    s = lam + ial * xp.sign(lam) * a**q + ibe * sd * ad**p
    return bp * sd * ad**tmp * (1.0 + qal * a**qm1) + e1 * xp.sign(s) + e2 * s, s


class FNTSMESO(QTRPolicy):
    name = "qtr/fntsm_eso"
    gains_cls = FNTSMESOGains
    # the kernel it owns: compiled on one env and on a batch when numba is installed (agents.compiled)
    kernel_law = staticmethod(fntsm_law)
    kernel_helpers = (fntsm_channel,)

    @staticmethod
    def kernel_module():
        from agents.qtr import kernel  # imports numba: only when a kernel is built

        return kernel

    def _setup(self, g):
        self._c = FNTSMConstants(1.0 / g.alpha, g.q, 1.0 / g.beta, g.p, g.beta / g.p, 2.0 - g.p, g.q / g.alpha,
                                 g.q - 1.0, g.eps1, g.eps2)

    def channel(self, lam, lamd, xp):
        return fntsm_channel(lam, lamd, self._c, xp)
