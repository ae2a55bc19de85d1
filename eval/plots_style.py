"""The look shared by the leaderboard's PNG figures (:mod:`eval.plots`): matplotlib on Agg,
font sizes, and the page's colours and dashes per entry (:func:`eval.plot_rules.styles`,
Okabe & Ito palette), so an entry looks the same in the PNGs and on ``index.html``.

Sizes are in points at :data:`DPI` dots per inch, the resolution the PNGs are written at
(9 pt there is 12.5 px: legible at the PNG's natural size).
"""

from __future__ import annotations

import functools

from eval.plot_rules import styles

DPI = 100  # dots per inch of the written PNGs
FONT = {"title": 10.5, "label": 10.0, "tick": 9.0, "legend": 9.0, "note": 9.0, "suptitle": 11.5}
LINE_WIDTH = 1.5  # pt, a smooth trace


def plt():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as pyplot

    return pyplot


def _linestyle(dash: str) -> str | tuple:
    """An SVG ``stroke-dasharray`` (px) as a matplotlib line style (lengths in line widths)."""
    if not dash:
        return "-"
    return (0, tuple(float(v) / LINE_WIDTH for v in dash.split()))


@functools.lru_cache(maxsize=64)
def _styles(entries: tuple[str, ...]) -> dict[str, tuple[str, str | tuple]]:
    return {e: (c, _linestyle(d)) for e, (c, d) in styles(list(entries)).items()}


def entry_style(env: dict, entry: str) -> tuple[str, str | tuple]:
    """(colour, matplotlib line style) of ``entry``: the page's colour per group (base name) and
    dash per seed row; entries not in ``env["entries"]`` get the group's next colour."""
    entries = list(env.get("entries", []))
    if entry not in entries:
        entries.append(entry)
    return _styles(tuple(entries))[entry]


def with_unit(label: str, unit: str) -> str:
    """``label [unit]``; ``[-]`` for a dimensionless (or unknown) unit, so every axis states one."""
    return f"{label} [{unit or '-'}]"


def ticks(ax) -> None:
    """Tick labels at :data:`FONT` size (set on the axes: ticks are made lazily at draw time)."""
    ax.tick_params(axis="both", which="both", labelsize=FONT["tick"])


def rank_order(env: dict, entries: list[str] | None = None) -> list[str]:
    """``entries`` (default: the env's) in the paper ranking's order, best first; then the
    unranked ones in the env's order, then any others as given."""
    pool = list(env.get("entries", [])) if entries is None else list(entries)
    ranked = [r["entry"] for r in (env.get("suites") or {}).get("paper", {}).get("ranking", [])]
    order = [e for e in ranked if e in pool]
    order += [e for e in env.get("entries", []) if e in pool and e not in order]
    return order + [e for e in pool if e not in order]
