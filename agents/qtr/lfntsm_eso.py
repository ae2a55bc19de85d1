"""Scheme 1: LFNTSM surface + new double-power reaching law + ESO
(docs/qtr.md#lfntsm-scheme-1).

Per channel, with lambda = x1_hat - x_d, lambdadot = x2_hat - xdot_d, a = |lambda|,
A = 1 + a, Lam = ln(1 + a) (paper eq. 13):

    s = A^p Lam sign(lambda) + (1/alpha) A^p Lam^q sign(lambda) + (1/beta) sig(lambdadot)^p
    sdot = h + (p/beta) |lambdadot|^(p-1) lambdaddot                             (eq. 14)
    h = A^(p-1) lambdadot [1 + p Lam + (p/alpha) Lam^q + (q/alpha) Lam^(q-1)]

reaching law (eq. 11) sdot = -(1 + |lambdadot|)(eps1 s + eps2 sig(s)^(m/n)) and the control
with ESO (eq. 17)

    nu = (beta/p) |lambdadot|^(1-p) h + f_hat - xddot_d + sigma_hat + (1 + |lambdadot|)(eps1 s + eps2 sig(s)^(m/n))
    u  = -g_hat^-1 nu

in the non-singular form (beta/p) sig(lambdadot)^(2-p) A^(p-1) [...] (never |lambdadot|^(1-p)
alone). Reconstructions (docs/qtr.md#extended-state-observer, docs/qtr.md#lfntsm-scheme-1), each
switchable: beta = 0.025 (printed 40: the state "crawls"), eso_xi = 0.05 (printed 3: the loop
diverges), reach_factor "lambda_dot" (printed (1 + |lambda|) in eq. 17, a lost dot).
``variant="paper_literal"`` restores all three.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

from agents.qtr.common import QTRPolicy, eso_phase, qtr_output
from smc_gym.backend import SCALAR, sig


@dataclass(frozen=True)
class LFNTSMESOGains:
    p: float = 1.7  # 1 < p < 2
    q: float = 3.0
    alpha: float = 10.0
    beta: float = 0.025  # [reconstructed] = 1/40; printed 40
    eps1: float = 0.6  # (1/s)
    eps2: float = 1.8
    m: float = 3.0  # n > m > 0, m/n = 0.75
    n: float = 4.0
    rho1: float = 10.0
    rho2: float = 10.0
    rho3: float = 10.0
    eso_xi: float = 0.05  # (s) [reconstructed]; printed 3.0
    reach_factor: str = "lambda_dot"  # [reconstructed]; "lambda" as printed in eq. 17
    variant: str = "reconstructed"  # "paper_literal": beta 40, eso_xi 3, reach_factor "lambda"


def lfntsm_terms(lam, lamd, g: LFNTSMESOGains, xp=SCALAR):
    """(s, h, equivalent term (beta/p)|lamd|^(1-p) h in non-singular form, reaching term).

    Units: lam (rad), lamd (rad/s); the equivalent and reaching terms are rad/s^2-like parts
    of nu. The reaching factor is (1 + |lamd|) or, with reach_factor="lambda", (1 + |lam|).
    """
    p, q, al, be = g.p, g.q, g.alpha, g.beta
    a = xp.abs(lam)
    A = 1.0 + a
    Lam = xp.log1p(a)
    sg = xp.sign(lam)
    Ap = A**p
    Lq = Lam**q
    s = Ap * Lam * sg + (1.0 / al) * Ap * Lq * sg + (1.0 / be) * sig(lamd, p, xp)
    br = A ** (p - 1.0) * (1.0 + p * Lam + (p / al) * Lq + (q / al) * Lam ** (q - 1.0))
    h = br * lamd
    eq = (be / p) * sig(lamd, 2.0 - p, xp) * br
    fac = 1.0 + (xp.abs(lamd) if g.reach_factor == "lambda_dot" else a)
    reach = fac * (g.eps1 * s + g.eps2 * sig(s, g.m / g.n, xp))
    return s, h, eq, reach


#: LFNTSMESO's channel constants (``_c``), as :func:`lfntsm_channel` reads them; a namedtuple made
#: at import (numba pickles its class by name into its cache index, agents.compiled.as_tuple)
LFNTSMConstants = namedtuple("LFNTSMConstants", ["p", "q", "ial", "ibe", "pm1", "pal", "qal", "qm1", "bp", "tmp",
                                                 "e1", "e2", "mn", "rdot"])


def lfntsm_law(o, s, c, m, h, ek, xp):
    """Scheme 1, one step: the ESO phase, :func:`lfntsm_channel` per channel, the output (agents.qtr.common)."""
    e, (l1, d1, l2, d2, l3, d3) = eso_phase(o, s, m, ek)
    return qtr_output(o, e, lfntsm_channel(l1, d1, c, xp), lfntsm_channel(l2, d2, c, xp), lfntsm_channel(l3, d3, c, xp), m, h)


def lfntsm_channel(lam, lamd, c, xp=SCALAR):
    """(nu_smc, s) of one channel (paper eqs. 13, 14, 11, 17 in non-singular form; the module
    docstring): :func:`lfntsm_terms` with the constants ``c`` (:class:`LFNTSMConstants`),
    lam (rad), lamd (rad/s); nu_smc is the part of nu without f_hat - xddot_d + sigma_hat."""
    p, q, ial, ibe, pm1, pal, qal, qm1, bp, tmp, e1, e2, mn, rdot = c
    a = xp.abs(lam)
    A = 1.0 + a
    Lam = xp.log1p(a)
    Ap = A**p
    Lq = Lam**q
    # sig(lamd, p) and sig(lamd, 2 - p) share sign and |.| (same values as backend.sig)
    sd, ad = xp.sign(lamd), xp.abs(lamd)
    s = Ap * xp.sign(lam) * (Lam + ial * Lq) + ibe * sd * ad**p
    br = (Ap / A) * (1.0 + p * Lam + pal * Lq + qal * Lam**qm1)
    fac = 1.0 + (ad if rdot else a)
    return bp * sd * ad**tmp * br + fac * (e1 * s + e2 * sig(s, mn, xp)), s


class LFNTSMESO(QTRPolicy):
    name = "qtr/lfntsm_eso"
    gains_cls = LFNTSMESOGains
    # the kernel it owns: compiled on one env and on a batch when numba is installed (agents.compiled)
    kernel_law = staticmethod(lfntsm_law)
    kernel_helpers = (lfntsm_channel,)

    @staticmethod
    def kernel_module():
        from agents.qtr import kernel  # imports numba: only when a kernel is built

        return kernel

    def _setup(self, g):
        # the hot path inlines lfntsm_terms with these constants (a test checks they agree)
        self._c = LFNTSMConstants(
            g.p, g.q, 1.0 / g.alpha, 1.0 / g.beta, g.p - 1.0, g.p / g.alpha, g.q / g.alpha, g.q - 1.0,
            g.beta / g.p, 2.0 - g.p, g.eps1, g.eps2, g.m / g.n, g.reach_factor == "lambda_dot",
        )

    def channel(self, lam, lamd, xp):
        return lfntsm_channel(lam, lamd, self._c, xp)
