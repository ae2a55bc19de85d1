"""Leaderboard figures (matplotlib, Agg), written atomically to ``<out>/plots/`` at 100 dpi.

Per env (``status == "ok"``):

- ``<plant>_responses.png`` (:mod:`eval.plots_responses`): tracking errors (log scale where they
  span decades), controls with chattering controllers in their own panels, falls marked.
- ``<plant>_metrics.png`` (:func:`metrics_figure`): horizontal bars, entries in the paper
  ranking's order (best at the top), one panel per suite score (each bar labelled with its rank
  in that suite and its value) and per main metric on the plot scenario (``ci``, ``energy``,
  ``peak_u``, ``rms_ss``, :mod:`smc_gym.metrics`); a log axis where the values span more than two
  decades; hatched bars for entries that fell (terminated or diverged) in some episode, which the
  ranking puts below every entry that never fell (:func:`eval.leaderboard.rank`); "no value"
  written in the row of an entry without a finite value.

Colours are the page's Okabe-Ito palette per entry (:mod:`eval.plots_style`); every axis has a
label with its unit. The figures only read the aggregated results: nothing here feeds the csv.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from eval.plots_responses import responses_figure
from eval.plots_style import DPI, FONT, entry_style, plt, rank_order, ticks, with_unit
from eval.site_common import fmt_plain, num
from smc_gym import atomic

__all__ = ["metrics_figure", "responses_figure", "write_plots"]

SCENARIO_METRICS = {  # metric -> what it is (panel title), on the plot scenario
    "ci": "chattering index",
    "energy": "control energy",
    "peak_u": "peak control",
    "rms_ss": "steady-state RMS error",
}
BAR_SPAN = 0.55  # the longest bar takes this fraction of the axis; its value label sits right of it
LOG_RATIO = 100.0  # a log value axis when max / min of the positive values exceeds this (2 decades)
ROW_H, PANEL_W = 0.36, 3.4  # in: height per entry row, width of one panel


def _plot_scenario(env: dict, paper: dict) -> str | None:
    traced = {tr.get("scenario") for tr in (env.get("traces") or {}).values()}
    scens = list(paper.get("scenarios", {}))
    return next((s for s in scens if s in traced), scens[0] if scens else None)


def _panels(env: dict) -> list[dict]:
    """One dict per panel: title, xlabel, vals (entry -> float | None), notes (entry -> (rank,
    falls) written around the value), fell (entries that fell in some episode of what the panel shows)."""
    out = []
    suites = env.get("suites") or {}
    for suite in sorted(suites, key=lambda s: s != "paper"):  # paper first, then the others as given
        d = suites[suite]
        vals, notes, fell = {}, {}, set()
        for r in d.get("ranking", []):
            e = r["entry"]
            vals[e] = num(r.get("score"))
            n_ep, n_ok = int(r.get("n_episodes") or 0), int(r.get("n_success") or 0)
            falls = n_ok < n_ep and not r.get("n_errors")
            if falls:
                fell.add(e)
            notes[e] = (f"#{r['rank']}" if r.get("rank") is not None else "", f"fell {n_ep - n_ok}/{n_ep}" if falls else "")
        out.append({"title": f"score, {suite} suite (#rank)", "vals": vals, "notes": notes, "fell": fell,
                    "xlabel": with_unit(f"mean {env.get('primary', 'score')}", env.get("primary_unit", ""))})
    paper = (env.get("suites") or {}).get("paper")
    scen = _plot_scenario(env, paper) if paper else None
    if scen:
        sc = paper["scenarios"][scen]["entries"]
        for m, what in SCENARIO_METRICS.items():
            vals, fell = {}, set()
            for e, rec in sc.items():
                vals[e] = num(((rec.get("stats") or {}).get(m) or {}).get("mean"))
                if rec.get("n_success", 0) < rec.get("n_ok", 0):
                    fell.add(e)
            out.append({"title": what, "scenario": scen, "vals": vals, "notes": {}, "fell": fell,
                        "xlabel": with_unit(m, env.get("units", {}).get(m, ""))})
    return out


def _value(v: float) -> str:
    """4 significant digits, powers of ten only below 1e-3 or from 1e5 (``10235``, not ``1.024e+04``)."""
    return f"{v:.0f}" if 1e3 <= abs(v) < 1e5 else fmt_plain(v, 4)


def _tick(v: float, _pos=None) -> str:
    """A linear axis tick: plain from 1e-3 to 1e5, else ``1.5e6`` (no matplotlib offset text)."""
    if v == 0 or 1e-3 <= abs(v) < 1e5:
        return f"{v:g}"
    m, ex = f"{v:.2e}".split("e")
    return f"{m.rstrip('0').rstrip('.')}e{int(ex)}"


def _why_none(v: float | None) -> str:
    if v is None:
        return "no value"
    return "no value (NaN)" if math.isnan(v) else "no value (∞)"


def _bar_panel(ax, env: dict, order: list[str], p: dict) -> None:
    import matplotlib.transforms as mtrans
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator

    row = mtrans.blended_transform_factory(ax.transAxes, ax.transData)  # x in axes fraction, y in rows
    vals = p["vals"]
    fin = np.array([vals[e] for e in order if vals.get(e) is not None and math.isfinite(vals[e])], dtype=np.float64)
    pos = fin[fin > 0]
    log = pos.size >= 2 and bool(np.all(fin > 0)) and float(pos.max() / pos.min()) > LOG_RATIO
    if log:
        lo = 10.0 ** math.floor(math.log10(float(pos.min())))
        hi = 10.0 ** (math.log10(lo) + (math.log10(float(pos.max())) - math.log10(lo)) / BAR_SPAN)
        ax.set_xscale("log")
    else:
        lo = min(0.0, float(fin.min())) if fin.size else 0.0
        top = float(fin.max()) if fin.size else 1.0
        hi = lo + ((top - lo) if top > lo else 1.0) / BAR_SPAN
    for i, e in enumerate(order):
        v = vals.get(e)
        if v is None or not math.isfinite(v):
            ax.text(0.015, i, _why_none(v), transform=row, ha="left", va="center", fontsize=FONT["note"],
                    style="italic", color="0.3")
            continue
        col, _ = entry_style(env, e)
        fell = e in p["fell"]
        ax.barh(i, v - lo, left=lo, height=0.68, color=col, alpha=0.55 if fell else 1.0, hatch="///" if fell else None,
                edgecolor="black" if fell else col, lw=0.8, gid=f"fell:{e}" if fell else None)
        rank, falls = p["notes"].get(e, ("", ""))
        ax.annotate("  ".join(x for x in (rank, _value(v), falls) if x), xy=(v, i), xytext=(4, 0),
                    textcoords="offset points", ha="left", va="center", fontsize=FONT["note"])
    ax.set_xlim(lo, hi)
    ax.xaxis.set_major_locator(LogLocator(numticks=5) if log else MaxNLocator(4))
    if not log:  # no offset text ("1e6" off in a corner): each tick says its value
        ax.xaxis.set_major_formatter(FuncFormatter(_tick))
    ax.set_ylim(len(order) - 0.5, -0.5)  # best at the top
    ax.set_title(p["title"], fontsize=FONT["title"])
    ax.set_xlabel(p["xlabel"], fontsize=FONT["label"])
    ax.grid(True, axis="x", color="0.88", lw=0.7)
    ax.set_axisbelow(True)
    ticks(ax)


def metrics_figure(env: dict):
    """The metrics figure of ``env`` (an env block of :func:`eval.leaderboard.aggregate`), or
    None when it has no suites."""
    if not env.get("suites"):
        return None
    from matplotlib.patches import Patch

    panels = _panels(env)
    order = rank_order(env)
    ncols = 2 if len(panels) > 1 else 1
    nrows = math.ceil(len(panels) / ncols)
    pyplot = plt()
    fig, axes = pyplot.subplots(nrows, ncols, sharey=True, squeeze=False, layout="constrained",
                                figsize=(1.9 + PANEL_W * ncols, nrows * (ROW_H * len(order) + 1.3) + 1.0))
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_visible(False)
            continue
        _bar_panel(ax, env, order, panels[k])
        if k % ncols == 0:
            ax.set_yticks(range(len(order)), order, fontsize=FONT["tick"])
            ax.set_ylabel("entry (paper rank order)", fontsize=FONT["label"])
    scen = next((p["scenario"] for p in panels if p.get("scenario")), "")
    fig.get_layout_engine().set(w_pad=0.06, wspace=0.07)  # in, fraction: apart tick labels of neighbours
    fig.suptitle(f"{env.get('env_id', '')}: what decides the ranking (lower is better)"
                 + (f"\nscores over each suite, then metrics on {scen} (mean over its seeds)" if scen else ""),
                 fontsize=FONT["suptitle"])
    if any(p["fell"] for p in panels):
        fig.legend([Patch(facecolor="0.8", edgecolor="black", hatch="///")],
                   ["fell (terminated or diverged) in some episodes: ranked below every entry that never fell"],
                   loc="outside lower center", fontsize=FONT["legend"], frameon=False)
    return fig


def _save(fig, path: Path) -> None:
    pyplot = plt()
    try:
        atomic.write_with(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png", metadata={"Software": None}))
    finally:
        pyplot.close(fig)


def write_plots(out: str | Path, envs: dict) -> list[Path]:
    """Write every figure of every ``ok`` env to ``<out>/plots/``; return the paths written."""
    out = Path(out) / "plots"
    written = []
    for env in envs.values():
        if env["status"] != "ok":
            continue
        for kind, maker in (("responses", responses_figure), ("metrics", metrics_figure)):
            fig = maker(env)
            if fig is not None:
                p = out / f"{env['plant']}_{kind}.png"
                _save(fig, p)
                written.append(p)
    return written
