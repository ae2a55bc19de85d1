"""Cart-pole baselines of the paper (docs/cartpole.md#controllers)."""

from agents.cartpole.ftsmc_sta import FTSMCSTA, FTSMCSTAGains
from agents.cartpole.gftsmc import GFTSMC, GFTSMCGains
from agents.cartpole.tsmc import TSMC, TSMCGains

POLICIES = {
    "tsmc": TSMC.build,
    "gftsmc": GFTSMC.build,
    "ftsmc_sta": FTSMCSTA.build,
}

__all__ = ["FTSMCSTA", "FTSMCSTAGains", "GFTSMC", "GFTSMCGains", "POLICIES", "TSMC", "TSMCGains"]
