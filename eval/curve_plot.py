"""The learning-curve figure of one plant (:mod:`eval.curves`): the primary metric against agent
steps, plant control steps on a second x axis, one line (the mean over scenarios of the mean
over training seeds x episodes) and one 95 % bootstrap band per method, the base SMC as a
horizontal line with its band, Okabe-Ito colours (:data:`eval.site_svg.PALETTE`), a log y axis
when the plotted values span more than two decades (:func:`eval.plot_rules.use_log`).

The PNG is written without a timestamp (matplotlib's PNG metadata holds only the software
name), so the same summary gives the same bytes.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from eval.plot_rules import use_log
from eval.plots_style import DPI, FONT, LINE_WIDTH, plt, ticks, with_unit
from eval.protocol import EnvProtocol
from eval.site_svg import PALETTE
from smc_gym import atomic

BASE_COLOUR = "#000000"


def plot_curves(path: str | Path, proto: EnvProtocol, summary: list[dict], periods: dict[str, int], suite: str,
                episodes: int) -> Path:
    """Write ``path`` (PNG) from the rows of ``<plant>_curves_summary.csv`` (as dicts);
    ``periods``: method -> agent period (control steps per agent step)."""
    pyplot = plt()
    fig, ax = pyplot.subplots(figsize=(7.0, 4.4), dpi=DPI)
    methods = [m for m in dict.fromkeys(r["method"] for r in summary) if not m.startswith("base")]
    # the second axis converts with the period most methods share; the others say theirs
    common = Counter(periods.get(m, 1) for m in methods).most_common(1)[0][0] if methods else 1
    plotted, any_fell = [], False
    for i, m in enumerate(methods):
        rows = sorted((r for r in summary if r["method"] == m), key=lambda r: r["agent_steps"])
        x = np.array([r["agent_steps"] for r in rows], dtype=np.float64)
        mean = np.array([r["mean"] for r in rows])
        lo, hi = np.array([r["ci_low"] for r in rows]), np.array([r["ci_high"] for r in rows])
        colour = PALETTE[i % len(PALETTE)]
        n_seeds = max(r["n_seeds"] for r in rows)
        label = f"{m} ({n_seeds} seed{'s' if n_seeds != 1 else ''})"
        if periods.get(m, 1) != common:
            label += f", agent period {periods.get(m, 1)}"
        ax.plot(x, mean, color=colour, lw=LINE_WIDTH, marker="o", ms=3, label=label)
        ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
        fell = np.array([r["success_rate"] < 1.0 for r in rows])
        if fell.any():  # an episode that ended early integrates its error over less time: marked
            ax.plot(x[fell], mean[fell], ls="none", marker="x", ms=7, mew=1.5, color=colour)
            any_fell = True
        plotted += [mean, lo, hi]
    for j, r in enumerate(r for r in summary if r["method"].startswith("base")):
        dash = (0, (6, 3)) if j == 0 else (0, (2, 2))
        ax.axhline(r["mean"], color=BASE_COLOUR, lw=LINE_WIDTH, ls=dash, label=r["method"].replace("base ", "base SMC "))
        ax.axhspan(r["ci_low"], r["ci_high"], color=BASE_COLOUR, alpha=0.08, lw=0)
        plotted.append(np.array([r["mean"], r["ci_low"], r["ci_high"]]))
    if use_log(plotted):
        ax.set_yscale("log")
    ax.set_xlabel(with_unit("agent steps", "-"), fontsize=FONT["label"])
    ax.set_ylabel(with_unit(f"{proto.primary.upper()} (mean, 95 % CI)", proto.primary_unit), fontsize=FONT["label"])
    top = ax.secondary_xaxis("top", functions=(lambda s: s * common, lambda c: c / common))
    top.set_xlabel(with_unit(f"plant control steps (agent steps x {common})", "-"), fontsize=FONT["label"])
    top.tick_params(labelsize=FONT["tick"])
    ticks(ax)
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"{proto.title}\n{proto.primary.upper()} on the {suite} scenarios, evaluation seeds 300000+ "
                 f"({episodes} per stochastic scenario)", fontsize=FONT["title"])
    if any_fell:
        ax.plot([], [], ls="none", marker="x", color="#555555", label="x: some episodes ended early (fell)")
    ax.legend(fontsize=FONT["legend"], loc="best")
    fig.tight_layout()
    out = Path(path)
    atomic.write_with(out, lambda tmp: fig.savefig(tmp, dpi=DPI, metadata={"Software": None}))
    pyplot.close(fig)
    return out
