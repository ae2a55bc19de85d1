"""Quanser 3-DOF Hover baselines of the paper (docs/hover.md#controllers)."""

from agents.hover.mstw import MSTW, MSTWGains
from agents.hover.stw import STW, STWGains

POLICIES = {
    "mstw": MSTW.build,
    "stw": STW.build,
}

__all__ = ["MSTW", "MSTWGains", "POLICIES", "STW", "STWGains"]
