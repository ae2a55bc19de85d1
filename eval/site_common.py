"""Shared helpers of the leaderboard page (:mod:`eval.site`): number formatting, escaping, ids, entry kinds, confidence intervals."""

from __future__ import annotations

import html
import math
import os
import re
from typing import Any
from urllib.parse import quote

import numpy as np

from eval.site_svg import sci_parts

KINDS = {
    "smc": "SMC baseline",
    "residual": "residual RL",
    "rl": "pure RL",
    "user": "user checkpoint",
}
LINE_POINTS = 600  # samples per plotted line (bands use every recorded sample)
CHATTER_FACTOR = 5.0  # an entry whose chattering index is >= this x the median is drawn as a band

# Student t quantiles t_(0.975, df) for df = 1..30 (then the normal 1.96)
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
         2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
         2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    return _T975[df - 1] if 1 <= df <= len(_T975) else 1.96


# ------------------------------------------------------------------------------ helpers
def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def href(path: str) -> str:
    """A relative link to a file of the results folder, every reserved character escaped
    (``#`` -> ``%23``, ``?`` -> ``%3F``, spaces ...), folder separators kept."""
    return quote(path.replace(os.sep, "/"), safe="/")


_SLUG = re.compile(r"[^A-Za-z0-9_-]+")


def slug(*parts: str) -> str:
    """An HTML id from names (``cartpole/residual#0`` -> ``cartpole-residual-0``), unique by a
    short hash of the original (two names never share an id)."""
    raw = "|".join(parts)
    h = format(abs(hash_str(raw)) % (36 ** 5), "x")
    return (_SLUG.sub("-", "-".join(parts)).strip("-") or "x") + "-" + h


def hash_str(s: str) -> int:
    import hashlib

    return int(hashlib.sha1(s.encode("utf-8")).hexdigest()[:10], 16)


def num(x: Any) -> float | None:
    """A float from a leaderboard value (``"inf"``/``"nan"`` strings included), None if empty."""
    if x is None or x == "":
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def fmt(x: float | None, digits: int = 4) -> str:
    if x is None:
        return "–"
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0:
        return "0"
    sp = sci_parts(x, digits, 1e5)
    if sp is not None:
        return f"{sp[0]}×10<sup>{sp[1]}</sup>"
    return f"{x:.{digits}g}"


def fmt_plain(x: float | None, digits: int = 4) -> str:
    return re.sub(r"<[^>]+>", "", fmt(x, digits)).replace("×10", "e")


def base_name(entry: str) -> str:
    return entry.split("#", 1)[0]


def entry_kind(entry: str, plant: str, registered: set[str] | None = None) -> str:
    """``residual`` / ``rl`` from the name (``<plant>/residual...``, ``<plant>/rl...``), ``smc``
    for the other registered names (or, without a registry, other ``<plant>/...`` names),
    ``user`` for anything else (a ``--policy NAME=...`` checkpoint)."""
    b = base_name(entry)
    if b.startswith(f"{plant}/residual"):
        return "residual"
    if b.startswith(f"{plant}/rl"):
        return "rl"
    if registered is not None:
        return "smc" if b in registered else "user"
    return "smc" if b.startswith(f"{plant}/") else "user"


def _registered() -> set[str] | None:
    try:
        import agents

        names: set[str] = set()
        for plant in ("cartpole", "qtr", "hover", "usv"):
            try:
                names.update(agents.list_policies(plant))
            except Exception:  # noqa: BLE001 - a plant whose agents do not import: prefix rule
                return None
        return names
    except Exception:  # noqa: BLE001
        return None


def stat_ci(st: dict | None) -> tuple[float | None, float | None, int]:
    """(mean, half-width of the 95 % confidence interval of the mean or None, n) of a stats
    dict of leaderboard.json; uses ``ci95`` / ``ci_lo``+``ci_hi`` when the data has them, else
    Student t with the sample std (``std`` there is the population one, ddof = 0)."""
    if not st:
        return None, None, 0
    m = num(st.get("mean"))
    n = int(st.get("n") or 0)
    if m is None:
        return None, None, n
    if st.get("ci95") is not None:
        return m, num(st.get("ci95")), n
    if st.get("ci_lo") is not None and st.get("ci_hi") is not None:
        lo, hi = num(st["ci_lo"]), num(st["ci_hi"])
        if lo is not None and hi is not None:
            return m, 0.5 * (hi - lo), n
    sd = num(st.get("std"))
    if n >= 2 and sd is not None and math.isfinite(sd) and math.isfinite(m):
        return m, t975(n - 1) * sd / math.sqrt(n - 1), n
    return m, None, n


def mean_ci(vals: list[float]) -> tuple[float | None, float | None]:
    a = np.asarray([v for v in vals if v is not None], dtype=np.float64)
    if a.size == 0:
        return None, None
    m = float(np.mean(a))
    if a.size >= 2 and np.all(np.isfinite(a)):
        return m, t975(a.size - 1) * float(np.std(a, ddof=1)) / math.sqrt(a.size)
    return m, None
