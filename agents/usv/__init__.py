"""USV formation baselines of the paper (docs/usv.md#controllers).

``make_policy("usv/asofntsmc", env, agent="usv_1")`` gives one follower's controller for the
parallel env; without ``agent`` it gives the stacked policy of the single-agent view
(``smc_gym/USVFormation-v0``) or, on the parallel env, a dict-in/dict-out policy.
"""

from agents.usv.asofntsmc import ASOFNTSMC, ASOFNTSMCGains
from agents.usv.asontsmc import ASONTSMC, ASONTSMCGains
from agents.usv.common import PerAgentPolicy, StackedPolicy, USVPolicy
from agents.usv.nftsmc39 import NFTSMC39, NFTSMC39Gains

POLICIES = {
    "asofntsmc": ASOFNTSMC.build,
    "asontsmc": ASONTSMC.build,
    "nftsmc39": NFTSMC39.build,
}

__all__ = [
    "ASOFNTSMC", "ASOFNTSMCGains", "ASONTSMC", "ASONTSMCGains", "NFTSMC39", "NFTSMC39Gains",
    "POLICIES", "PerAgentPolicy", "StackedPolicy", "USVPolicy",
]
