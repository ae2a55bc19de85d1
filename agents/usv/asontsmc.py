"""Adaptive second-order nonsingular terminal SMC (ASONTSMC, paper Figs. 11-13;
docs/usv.md#asontsmc) [A].

The paper never writes it out; it is ASOFNTSMC (:mod:`agents.usv.asofntsmc`) with K2 = 0:
``s2 = s1 + K3 sig(s1dot)^(a/b)`` and no K2 term in tau_eq. Same a/b, phi, bh(0), bh_max
and anti-windup.
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.usv.asofntsmc import ASOFNTSMC, ASOFNTSMCGains


@dataclass(frozen=True)
class ASONTSMCGains(ASOFNTSMCGains):
    K2: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the fast (K2) term removed [A]


class ASONTSMC(ASOFNTSMC):
    name = "usv/asontsmc"
    gains_cls = ASONTSMCGains
