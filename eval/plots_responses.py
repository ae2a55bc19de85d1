"""``<plant>_responses.png`` (:mod:`eval.plots`): what each entry did on the protocol's plot
scenario (paper suite, first seed), drawn so the numbers that decide the ranking can be seen.

- **Tracking errors**, one panel per tracked channel: ``e = y - r`` in the metric's units (deg
  where the protocol's error unit is deg, the USV's formation errors in m / rad); where the
  errors span more than two decades (:func:`eval.plot_rules.use_log`) the panel shows ``|e|`` on
  a log axis, limited to five decades below its peak so zero crossings do not dive forever.
- **Controls**, one panel per channel. Chattering controllers, those whose chattering index on
  this episode is at least ``CHATTER_FACTOR`` x the median of the entries
  (:func:`eval.plot_rules.chattering`, the page's rule), get their own row of panels so they do
  not bury the smooth traces.
- **Falls**: an episode whose ``success`` metric is 0 (terminated or diverged, see
  :mod:`eval.episodes`) ends in an ``X`` marker at its last sample in every panel, and its
  legend label says when it ended.
"""

from __future__ import annotations

import math

import numpy as np

from eval.plot_rules import chattering, split_label, use_log
from eval.plots_style import FONT, LINE_WIDTH, entry_style, plt, rank_order, ticks, with_unit
from eval.site_common import CHATTER_FACTOR, num
from eval.site_svg import _envelope
from eval.site_traces import Trace, _trace_from_cache

LOG_DECADES = 5.0  # a log error axis shows at most this many decades below its peak
PANEL_W, PANEL_H = 3.7, 2.55  # in, one panel with its labels
ENVELOPE_BINS = 120  # time bins of a control band (about 2.4 px each at the panel width)


def _scenario_record(env: dict, scen: str) -> dict:
    """The scenario's block of the leaderboard (``suites[suite]["scenarios"][scen]``), paper first."""
    suites = env.get("suites") or {}
    for suite in ["paper"] + [s for s in suites if s != "paper"]:
        sc = (suites.get(suite) or {}).get("scenarios", {}).get(scen)
        if sc is not None:
            return sc
    return {}


def _episode(sc: dict, entry: str, seed) -> dict:
    eps = sc.get("entries", {}).get(entry, {}).get("episodes", [])
    return next((ep for ep in eps if ep.get("seed") == seed), {})


def _columns(counts: list[int]) -> int:
    """Panels per row: 1 for single channels, else 3 or 2, whichever leaves fewer empty cells."""
    if max(counts) <= 1:
        return 1
    waste = {c: sum(math.ceil(n / c) * c - n for n in counts if n) for c in (3, 2)}
    return min(waste, key=lambda c: (waste[c], -c))


def _log_limits(arrays: list[np.ndarray]) -> tuple[float, float]:
    a = np.concatenate([np.abs(x[np.isfinite(x)]) for x in arrays])
    a = a[a > 0]
    hi = float(a.max())
    lo = max(float(a.min()), hi * 10.0 ** -LOG_DECADES)
    return lo / 1.5, hi * 2.0


def _panel_error(ax, env, traces, ents, c, fell) -> None:
    first = traces[ents[0]]
    name, unit = split_label(first.e_labels[c] if c < len(first.e_labels) else f"e{c + 1}")
    has = [e for e in ents if traces[e].e.ndim == 2 and traces[e].e.shape[1] > c]
    arrs = [traces[e].e[:, c] for e in has]
    log = use_log(arrs)
    formation = env.get("plant") == "usv" or name.startswith("z")
    for e in has:
        tr = traces[e]
        y = np.abs(tr.e[:, c]) if log else tr.e[:, c]
        if log:
            y = np.where(y > 0, y, np.nan)
        col, ls = entry_style(env, e)
        ax.plot(tr.t, y, color=col, ls=ls, lw=LINE_WIDTH, label=e)
        if e in fell and tr.t.size:
            _mark_fall(ax, e, col, tr.t, y)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(*_log_limits(arrs))
    else:
        ax.axhline(0.0, color="0.55", lw=0.8, zorder=0)
    what = "formation error" if formation else "tracking error"
    ax.set_title(f"{what} {name}" + (" (log scale)" if log else ""), fontsize=FONT["title"])
    sym = name if formation else "e"
    ax.set_ylabel(with_unit(f"|{sym}|" if log else (sym if formation else "e = y − r"), unit), fontsize=FONT["label"])


def _panel_control(ax, env, traces, ents, c, fell, chat_panel: bool, split: bool) -> None:
    """Control channel ``c`` of ``ents`` as min/max envelopes (:func:`eval.site_svg._envelope`,
    the page's bands) under their middle lines; ``split``: the figure has chattering panels too."""
    first = traces[ents[0]] if ents else next(iter(traces.values()))
    name, unit = split_label(first.u_labels[c] if c < len(first.u_labels) else f"u{c + 1}")
    lines = []
    for e in ents:
        tr = traces[e]
        if tr.u.ndim != 2 or tr.u.shape[1] <= c or tr.tu.size != tr.u.shape[0] or not tr.tu.size:
            continue
        col, ls = entry_style(env, e)
        x, lo, hi = _envelope(tr.tu, tr.u[:, c], bins=ENVELOPE_BINS)
        ax.fill_between(x, lo, hi, color=col, alpha=0.2, lw=0, zorder=1, gid=f"band:{e}")
        lines.append((e, col, ls, x, 0.5 * (lo + hi)))
    for e, col, ls, x, mid in lines:  # every line over every band
        ax.plot(x, mid, color=col, ls=ls, lw=LINE_WIDTH, label=e, zorder=3)
        if e in fell:
            _mark_fall(ax, e, col, x, mid)
    if not lines:
        ax.text(0.5, 0.5, "no control recorded", transform=ax.transAxes, ha="center", va="center",
                fontsize=FONT["note"], color="0.35")
    ax.set_title(f"control {name}" + ((", chattering" if chat_panel else ", others") if split else ""),
                 fontsize=FONT["title"])
    ax.set_ylabel(with_unit(name, unit), fontsize=FONT["label"])


def _mark_fall(ax, entry: str, col: str, t: np.ndarray, y: np.ndarray) -> None:
    ok = np.flatnonzero(np.isfinite(y))
    if not ok.size:
        return
    k = ok[-1]
    ax.plot([t[k]], [y[k]], ls="none", marker="X", ms=11, mfc=col, mec="black", mew=1.0, zorder=6,
            clip_on=False, gid=f"fall:{entry}")  # unclipped: a fall at the axis limit stays whole
    ax.margins(y=0.08)


def responses_figure(env: dict):
    """The responses figure of ``env`` (an env block of :func:`eval.leaderboard.aggregate` with
    its ``traces``), or None when nothing was recorded."""
    raw = env.get("traces") or {}
    if not raw:
        return None
    traces: dict[str, Trace] = {e: _trace_from_cache(tr, e, tr.get("seed")) for e, tr in raw.items()}
    ents = rank_order(env, list(traces))
    first_raw = raw[ents[0]]
    scen = first_raw.get("scenario", "")
    sc = _scenario_record(env, scen)
    fell: dict[str, float] = {}
    for e in ents:
        if num(_episode(sc, e, traces[e].seed).get("metrics", {}).get("success")) == 0.0 and traces[e].t.size:
            fell[e] = float(traces[e].t[-1])
    chat = chattering(traces, sc)
    n_e = max(tr.e.shape[1] if tr.e.ndim == 2 else 0 for tr in traces.values())
    n_u = max(tr.u.shape[1] if tr.u.ndim == 2 else 0 for tr in traces.values())
    sections = [("error", n_e), ("control", n_u), ("chattering", n_u if chat else 0)]
    sections = [(k, n) for k, n in sections if n]
    ncols = _columns([n for _, n in sections])
    rows = [math.ceil(n / ncols) for _, n in sections]
    pyplot = plt()
    n_leg = len(ents) + bool(fell) + 1
    leg_cols = 1 if ncols == 1 else 2
    leg_h = 0.3 + 0.24 * math.ceil(n_leg / leg_cols)  # in
    fig = pyplot.figure(figsize=(max(PANEL_W * ncols, 6.4), PANEL_H * sum(rows) + leg_h + 0.45), layout="constrained")
    gs = fig.add_gridspec(sum(rows) + 1, ncols, height_ratios=[leg_h] + [PANEL_H] * sum(rows))
    _legend(fig.add_subplot(gs[0, :]), env, ents, chat, fell, leg_cols)
    row0 = 1
    for (kind, n), nr in zip(sections, rows):
        for c in range(n):
            ax = fig.add_subplot(gs[row0 + c // ncols, c % ncols])
            if kind == "error":
                _panel_error(ax, env, traces, ents, c, fell)
            else:
                _panel_control(ax, env, traces, [e for e in ents if (e in chat) == (kind == "chattering")], c,
                               fell, chat_panel=kind == "chattering", split=bool(chat))
            ax.set_xlabel("time t [s]", fontsize=FONT["label"])
            ax.grid(True, which="major", color="0.88", lw=0.7)
            ticks(ax)
        row0 += nr
    seed = first_raw.get("seed", "")
    title = f"{env.get('env_id', '')}: tracking errors and controls on {scen} (seed {seed})"
    if len(title) * 0.55 * FONT["suptitle"] / 72 > 0.95 * fig.get_figwidth():  # about the text's width, in
        title = title.replace(": ", "\n", 1)
    fig.suptitle(title, fontsize=FONT["suptitle"])
    return fig


def _legend(ax, env, ents, chat, fell, ncol: int) -> None:
    """The legend of the figure in its own axes ``ax`` (no frame, no axis; gid ``legend``), read
    row by row in the paper ranking's order."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles, labels = [], []
    for e in ents:
        col, ls = entry_style(env, e)
        handles.append(Line2D([], [], color=col, ls=ls, lw=2.0))
        lab = e
        if e in chat:
            lab += f" (chattering, CI ≥ {CHATTER_FACTOR:g}× median: own panels)"
        if e in fell:
            lab += f" (fell at t = {fell[e]:.3g} s)"
        labels.append(lab)
    if fell:
        handles.append(Line2D([], [], ls="none", marker="X", ms=10, mfc="white", mec="black"))
        labels.append("end of an episode that fell / diverged")
    handles.append(Patch(facecolor="0.75", alpha=0.5, lw=0))
    labels.append("control: band min–max, line its middle")
    ncol = max(1, min(ncol, len(handles)))
    # matplotlib fills the legend column by column: reorder so it reads row by row
    idx = [i for col in range(ncol) for i in range(len(handles)) if i % ncol == col]
    ax.set_axis_off()
    ax.set_gid("legend")
    ax.legend([handles[i] for i in idx], [labels[i] for i in idx], loc="center", ncol=ncol,
              fontsize=FONT["legend"], frameon=False, borderaxespad=0.0, handlelength=3.2)
