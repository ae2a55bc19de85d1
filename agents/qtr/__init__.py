"""QTR attitude baselines of the paper (docs/qtr.md#controllers), both with the ESO of
docs/qtr.md#extended-state-observer."""

from agents.qtr.eso import ESO, ESOGains
from agents.qtr.fntsm_eso import FNTSMESO, FNTSMESOGains, fntsm_terms
from agents.qtr.lfntsm_eso import LFNTSMESO, LFNTSMESOGains, lfntsm_terms

POLICIES = {
    "lfntsm_eso": LFNTSMESO.build,  # scheme 1
    "fntsm_eso": FNTSMESO.build,  # scheme 2
}

__all__ = [
    "ESO", "ESOGains", "FNTSMESO", "FNTSMESOGains", "LFNTSMESO", "LFNTSMESOGains", "POLICIES",
    "fntsm_terms", "lfntsm_terms",
]
