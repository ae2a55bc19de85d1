"""The plotting rules shared by the page (:mod:`eval.site_plots`, :mod:`eval.site_tables`) and
the PNGs (:mod:`eval.plots`), written once: which entries chatter, when an error axis is
logarithmic, each entry's colour and dash, a label's ``name [unit]`` parts.

It imports only the page's leaf modules (``site_svg``, ``site_common``, ``site_traces``), so
both the page and the PNG code can import it without an import circle.
"""

from __future__ import annotations

import math
import re

import numpy as np

from eval import site_svg as S
from eval.site_common import CHATTER_FACTOR, base_name, num
from eval.site_traces import Trace

LOG_SPAN = 100.0  # a log error axis when max |e| / 5th percentile of |e| exceeds this (2 decades)


def split_label(label: str) -> tuple[str, str]:
    """``"phi [deg]"`` -> ``("phi", "deg")``; a label without ``[unit]`` -> ``(label, "")``."""
    m = re.fullmatch(r"(.*?)\s*\[(.*)\]\s*", label or "")
    return (m.group(1), m.group(2)) if m else (label, "")


def styles(entries: list[str]) -> dict[str, tuple[str, str]]:
    """entry -> (colour, SVG dash): the Okabe-Ito colour :data:`eval.site_svg.PALETTE` of its
    group (base name, first seen first), the group's dash for the base entry and the next
    dashes, in turn, for its seed rows (``name#k``)."""
    groups: dict[str, int] = {}
    rows: dict[str, int] = {}
    out = {}
    for e in entries:
        g = groups.setdefault(base_name(e), len(groups))
        k = 0 if e == base_name(e) else rows.setdefault(base_name(e), 0) + 1
        if k:
            rows[base_name(e)] = k
        out[e] = (S.PALETTE[g % len(S.PALETTE)], S.DASHES[(g if not k else k) % len(S.DASHES)])
    return out


def use_log(arrays: list[np.ndarray]) -> bool:
    """True when the nonzero finite ``|values|`` (at least 10) span more than two decades,
    measured from their 5th percentile (one near-zero crossing does not decide it)."""
    if not arrays:
        return False
    a = np.abs(np.concatenate([np.asarray(x, dtype=np.float64).ravel() for x in arrays]))
    a = a[np.isfinite(a) & (a > 0)]
    return a.size >= 10 and float(a.max()) / max(float(np.percentile(a, 5)), 1e-300) > LOG_SPAN


def chattering(traces: dict[str, Trace], sc: dict) -> set[str]:
    """Entries whose chattering index on their traced episode (the ``ci`` metric of
    ``sc["entries"][entry]["episodes"]``, else the trace's total variation of ``u`` per second)
    is at least ``CHATTER_FACTOR`` x the median over the entries (needs two entries)."""
    cis: dict[str, float] = {}
    for e, tr in traces.items():
        eps = sc.get("entries", {}).get(e, {}).get("episodes", [])
        ci = num(next((ep.get("metrics", {}) for ep in eps if ep.get("seed") == tr.seed), {}).get("ci"))
        if ci is None and tr.u.size > 1:
            ci = float(np.abs(np.diff(tr.u, axis=0)).sum()) / max(float(np.diff(tr.tu).sum()), 1e-12)
        if ci is not None and math.isfinite(ci):
            cis[e] = ci
    med = float(np.median(list(cis.values()))) if len(cis) >= 2 else 0.0
    return {e for e, v in cis.items() if med > 0 and v >= CHATTER_FACTOR * med}
