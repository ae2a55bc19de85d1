"""Quanser 3-DOF Hover baselines of seed 002 (spec quanser_hover.md section 6)."""

from agents.hover.mstw import MSTW, MSTWGains
from agents.hover.stw import STW, STWGains

POLICIES = {
    "mstw": MSTW.build,
    "stw": STW.build,
}

__all__ = ["MSTW", "MSTWGains", "POLICIES", "STW", "STWGains"]
