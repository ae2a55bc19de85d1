"""The page's HTML tables (:mod:`eval.site`): the ranking per env and suite, the metrics per scenario."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from eval.plot_rules import split_label
from eval.site_common import (
    KINDS,
    _e,
    base_name,
    fmt,
    fmt_plain,
    mean_ci,
    num,
    slug,
    stat_ci,
    t975,
)

# ------------------------------------------------------------------------------- tables
_split_label = split_label


def _cell(v: float | None, ci: float | None = None, n: int = 0, extra_cls: str = "", title: str = "",
          interval: tuple[float, float] | None = None) -> str:
    sv = "" if v is None or math.isnan(v) else ("Infinity" if v == math.inf else repr(float(v)))
    txt = fmt(v)
    tip = title
    if interval is not None and v is not None and math.isfinite(v):
        lo, hi = interval  # a bootstrap interval (eval.stats): not symmetric about the mean
        txt += f' <span class="ci">[{fmt(lo, 2)}, {fmt(hi, 2)}]</span>'
        tip = tip or f"mean {fmt_plain(v, 6)}, 95% bootstrap confidence interval [{fmt_plain(lo, 6)}, {fmt_plain(hi, 6)}]"
    elif ci is not None and v is not None and math.isfinite(v):
        txt += f' <span class="ci">± {fmt(ci, 2)}</span>'
        tip = tip or f"mean {fmt_plain(v, 6)}, 95% CI [{fmt_plain(v - ci, 6)}, {fmt_plain(v + ci, 6)}], n = {n}"
    elif n > 1 and not tip:
        tip = f"mean of n = {n}"
    cls = f' class="num {extra_cls}"'.replace(" \"", "\"")
    t = f' title="{_e(tip)}"' if tip else ""
    return f'<td{cls} data-v="{sv}"{t}>{txt}</td>'


def _th(label: str, unit: str = "", kind: str = "num", extra: str = "", title: str = "") -> str:
    u = f'<span class="unit">{_e(unit)}</span>' if unit else ""
    t = f' title="{_e(title)}"' if title else ""
    return (f'<th scope="col" data-type="{kind}" aria-sort="none"{extra}{t}><button type="button" class="sort">'
            f'{label}{u}<span class="arrow" aria-hidden="true"></span></button></th>')


@dataclass
class Row:
    entry: str
    kind: str
    cells: list[str]  # after the entry/kind cells
    rank: int | None = None
    tie: bool = False
    status: str = ""
    child: bool = False
    synthetic: bool = False  # a group row computed over its seed rows


def _groups(rows: list[Row], make_group) -> list[list[Row]]:
    """Rows grouped: a learned entry's ``name#k`` rows follow its ``name`` row (made by
    ``make_group(base, children)`` when the data has none); order of first appearance."""
    order: list[str] = []
    by: dict[str, dict] = {}
    for r in rows:
        b = base_name(r.entry)
        if b not in by:
            by[b] = {"head": None, "kids": []}
            order.append(b)
        if r.entry == b:
            by[b]["head"] = r
        else:
            r.child = True
            by[b]["kids"].append(r)
    out = []
    for b in order:
        g = by[b]
        head = g["head"]
        if head is None:
            if len(g["kids"]) == 1:  # a single seed row is its own group
                k = g["kids"][0]
                k.child = False
                out.append([k])
                continue
            head = make_group(b, g["kids"])
        out.append([head] + g["kids"])
    return out


def _tbody(group: list[Row], tid: str) -> str:
    head = group[0]
    kids = group[1:]
    gid = slug("grp", tid, head.entry)
    out = [f'<tbody class="grp" id="{gid}" data-kind="{head.kind}" data-entry="{_e(head.entry)}">']
    for r in group:
        cls = ["child"] if r.child else (["group"] if kids else [])
        if r.rank is None and not r.child and not r.synthetic and r.status.startswith("failed"):
            cls.append("failed")
        rank_txt = "–" if r.rank is None else (f"{r.rank}=" if r.tie else str(r.rank))
        rank_v = "" if r.rank is None else str(r.rank)
        if r.synthetic:
            rank_txt = "–"
        name = _e(r.entry)
        if kids and not r.child:
            toggle = (f'<button type="button" class="toggle" aria-expanded="true" aria-controls="{gid}" '
                      f'title="show or hide the per-seed rows">▾</button> ')
            extra = f' <span class="nseeds">{len(kids)} seeds{", mean" if r.synthetic else ""}</span>'
        else:
            toggle, extra = "", ""
        rid = slug("row", tid, r.entry)
        row_attrs = f' id="{rid}" class="{" ".join(cls)}" data-kind="{r.kind}" data-entry="{name}"'
        if r.child:
            row_attrs += f' data-parent="{gid}"'
        if r.synthetic:
            row_attrs += ' data-synthetic="1"'
        out.append(
            f"<tr{row_attrs}>"
            f'<td class="num rank" data-v="{rank_v}">{rank_txt}</td>'
            f'<th scope="row" class="entry" data-v="{name}">{toggle}<code>{name}</code>{extra}</th>'
            f'<td class="kind" data-v="{_e(KINDS[r.kind])}"><span class="k k-{r.kind}">{_e(KINDS[r.kind])}</span></td>'
            + "".join(r.cells) + "</tr>"
        )
    out.append("</tbody>")
    return "".join(out)


def _status_cell(status: str, err: str = "") -> str:
    s = status or ""
    if s == "ok":
        return '<td class="status ok" data-v="ok">ok</td>'
    short = s if len(s) < 60 else s[:57] + "…"
    return f'<td class="status bad" data-v="{_e(s)}" title="{_e(s + (" " + err if err and err not in s else ""))}">{_e(short)}</td>'


def _seed_group_cells(kids: list[Row], ncols: int) -> list[str]:
    """Cells of a synthetic group row: per column the mean over the seed rows and a 95 % CI
    across them (from the cells' data-v values)."""
    vals: list[list[float | None]] = [[] for _ in range(ncols)]
    for k in kids:
        for j, c in enumerate(k.cells[:ncols]):
            m = re.search(r'data-v="([^"]*)"', c)
            v = m.group(1) if m else ""
            try:
                vals[j].append(float(v.replace("Infinity", "inf")) if v else None)
            except ValueError:
                vals[j].append(None)
    cells = []
    for j in range(ncols):
        c0 = kids[0].cells[j]
        if 'class="num' not in c0:
            cells.append('<td data-v=""></td>')
            continue
        v = [x for x in vals[j] if x is not None]
        m, ci = mean_ci(v)
        cells.append(_cell(m, ci, len(v), title=f"mean over {len(v)} seed entries" + (
            f", 95% CI across them ± {fmt_plain(ci)}" if ci is not None else "")))
    return cells


def ranking_table(env: dict, suite: str, s: dict, kinds: dict[str, str], tid: str) -> str:
    units = env.get("units", {})
    scen = list(s.get("scenarios", {}))
    primary = env["primary"]
    short = _short(scen)
    cols = [_th("rank", extra=' class="c-rank"'), _th("entry", kind="str", extra=' class="c-entry"'), _th("kind", kind="str"),
            _th("score", env.get("primary_unit", ""), title=f"mean over the suite's scenarios of the mean {primary} (lower is better)")]
    cols += [_th(f"{_e(primary)} <small>{_e(sh)}</small>", env.get("primary_unit", ""),
                 extra=f' data-scenario="{_e(sc)}"', title=f"mean {primary} on {sc}") for sc, sh in zip(scen, short)]
    cols += [_th("chattering", units.get("ci", ""), title="chattering index (ci), mean over scenarios"),
             _th("effort", units.get("energy", ""), title="control energy sum dt u^2, mean over scenarios"),
             _th("settling", "s", title="settling time, mean over scenarios"),
             _th("success", title="episodes that ran their full horizon / episodes"),
             _th("status", kind="str")]
    rows = []
    for r in s.get("ranking", []):
        entry = r["entry"]
        per = [s["scenarios"][sc]["entries"].get(entry, {}).get("stats", {}) for sc in scen]
        lo, hi = num(r.get("score_ci_lo")), num(r.get("score_ci_hi"))
        if lo is not None and hi is not None and hi > lo:  # the leaderboard's stratified bootstrap
            cells = [_cell(num(r.get("score")), interval=(lo, hi))]
        else:
            cells = [_cell(num(r.get("score")), *_score_ci(per, primary))]
        if r.get("not_separable"):
            g = r.get("separable_group")
            cells[0] = cells[0].replace("</td>", f' <span class="ns" title="not separable from the entries of group {_e(str(g))}: '
                                        f'same success rate, overlapping 95 % confidence intervals">&asymp;{_e(str(g))}</span></td>', 1)
        for sc, st in zip(scen, per):
            m, ci, n = stat_ci(st.get(primary))
            cells.append(_cell(m, ci, n).replace("<td ", f'<td data-scenario="{_e(sc)}" ', 1))
        for met in ("ci", "energy", "settling_time"):
            ms = [num((st.get(met) or {}).get("mean")) for st in per]
            v = float(np.mean(ms)) if ms and all(x is not None for x in ms) else None
            cells.append(_cell(v))
        n_ep, n_s = int(r.get("n_episodes") or 0), int(r.get("n_success") or 0)
        frac = n_s / n_ep if n_ep else 0.0
        cells.append(f'<td class="num succ{" partial" if n_s < n_ep else ""}" data-v="{frac!r}">{n_s}/{n_ep}</td>')
        cells.append(_status_cell(r.get("status", ""), r.get("error", "")))
        rows.append(Row(entry, kinds[entry], cells, rank=r.get("rank"), tie=bool(r.get("tie")), status=r.get("status", "")))
    ncols = len(cols) - 3

    def make_group(b: str, kids: list[Row]) -> Row:
        cells = _seed_group_cells(kids, ncols - 2)  # every column but success and status
        succ = [k.cells[-2] for k in kids]
        tot = [re.search(r">(\d+)/(\d+)<", c) for c in succ]
        a = sum(int(m.group(1)) for m in tot if m)
        b_ = sum(int(m.group(2)) for m in tot if m)
        cells.append(f'<td class="num succ{" partial" if a < b_ else ""}" data-v="{(a / b_ if b_ else 0.0)!r}">{a}/{b_}</td>')
        cells.append('<td class="status" data-v="">seed mean</td>')
        return Row(b, kids[0].kind, cells, synthetic=True)

    groups = _groups(rows, make_group)
    body = "".join(_tbody(g, tid) for g in groups)
    cap = (f"Ranking, {_e(env['env_id'])}, suite {_e(suite)}: lower score is better; ordered by success rate, then "
           f"score; [lo, hi] is the 95% bootstrap confidence interval of the score (stratified by scenario), ± the 95% "
           f"confidence interval of a mean, where there are several episodes; &asymp;g marks entries not separable "
           f"from the others of group g.")
    return (f'<p class="tcap" aria-hidden="true">{cap}</p><div class="tablewrap"><table class="rank sortable" '
            f'id="{tid}" data-suite="{_e(suite)}"><caption class="sr">{cap}</caption><thead><tr>{"".join(cols)}</tr></thead>{body}</table></div>')


def _score_ci(per: list[dict], primary: str) -> tuple[float | None, int]:
    """95 % CI half-width of the suite score (mean over scenarios of per-scenario means),
    when every scenario has >= 2 episodes: sqrt(sum_i s_i^2 / n_i) / S with t(min n_i - 1)."""
    var, ns = 0.0, []
    for st in per:
        d = st.get(primary) or {}
        n, sd = int(d.get("n") or 0), num(d.get("std"))
        if n < 2 or sd is None or not math.isfinite(sd):
            return None, 0
        s2 = sd * sd * n / (n - 1)
        var += s2 / n
        ns.append(n)
    if not ns:
        return None, 0
    return t975(min(ns) - 1) * math.sqrt(var) / len(ns), sum(ns)


SCEN_METRICS = (("ci", "chattering"), ("energy", "effort"), ("settling_time", "settling"),
                ("overshoot", "overshoot"), ("peak_u", "peak |u|"), ("rms_ss", "steady RMS"))


def scenario_table(env: dict, suite: str, scen: str, sc: dict, kinds: dict[str, str], order: list[str], tid: str) -> str:
    units = env.get("units", {})
    primary = env["primary"]
    metrics = [(primary, primary)] + [(m, lab) for m, lab in SCEN_METRICS if m != primary]
    present = [m for m in metrics if any((v.get("stats", {}).get(m[0]) or {}).get("mean") is not None
                                         for v in sc.get("entries", {}).values())]
    cols = [_th("rank", extra=' class="c-rank"'), _th("entry", kind="str", extra=' class="c-entry"'), _th("kind", kind="str")]
    cols += [_th(_e(lab), units.get(m, ""), title=m) for m, lab in present]
    cols += [_th("success"), _th("status", kind="str")]
    ents = [e for e in order if e in sc.get("entries", {})] + [e for e in sc.get("entries", {}) if e not in order]
    rows = []
    ranks = {}
    for e in ents:
        st = sc["entries"][e].get("stats", {})
        ranks[e] = num((st.get(primary) or {}).get("mean"))
    ok_sorted = sorted((v, e) for e, v in ranks.items() if v is not None and not math.isnan(v)
                       and not sc["entries"][e].get("error"))
    rank_of = {e: i + 1 for i, (_, e) in enumerate(ok_sorted)}
    for e in ents:
        v = sc["entries"][e]
        st = v.get("stats", {})
        cells = [_cell(*stat_ci(st.get(m))) for m, _ in present]
        n_ep, n_s = int(v.get("n_episodes") or 0), int(v.get("n_success") or 0)
        cells.append(f'<td class="num succ{" partial" if n_s < n_ep else ""}" data-v="{(n_s / n_ep if n_ep else 0.0)!r}">'
                     f'{n_s}/{n_ep}</td>')
        err = v.get("error") or ""
        status = "ok" if not err else f"failed: {err}"
        if not err and n_s < n_ep:
            status = f"unsuccessful in {n_ep - n_s}/{n_ep} (fell or diverged)"
        cells.append(_status_cell(status))
        rows.append(Row(e, kinds[e], cells, rank=rank_of.get(e), status=status))
    ncols = len(cols) - 3

    def make_group(b: str, kids: list[Row]) -> Row:
        cells = _seed_group_cells(kids, ncols - 2)
        tot = [re.search(r">(\d+)/(\d+)<", k.cells[-2]) for k in kids]
        a = sum(int(m.group(1)) for m in tot if m)
        b_ = sum(int(m.group(2)) for m in tot if m)
        cells.append(f'<td class="num succ" data-v="{(a / b_ if b_ else 0.0)!r}">{a}/{b_}</td>')
        cells.append('<td class="status" data-v="">seed mean</td>')
        return Row(b, kids[0].kind, cells, synthetic=True)

    rows.sort(key=lambda r: (r.rank is None, r.rank or 0))
    body = "".join(_tbody(g, tid) for g in _groups(rows, make_group))
    seeds = sc.get("seeds", [])
    cap = (f"{_e(scen)} (v{_e(sc.get('version', ''))}, {'stochastic' if sc.get('stochastic') else 'deterministic'}, "
           f"seeds {_e(_seeds(seeds))}): mean ± 95% CI over episodes; rank by mean {_e(primary)} on this scenario")
    return (f'<p class="tcap" aria-hidden="true">{cap}</p><div class="tablewrap"><table class="scen sortable" '
            f'id="{tid}"><caption class="sr">{cap}</caption>'
            f'<thead><tr>{"".join(cols)}</tr></thead>{body}</table></div>')


def _seeds(seeds: list) -> str:
    if len(seeds) <= 4:
        return ", ".join(map(str, seeds))
    return f"{seeds[0]} … {seeds[-1]} ({len(seeds)})"


def _short(names: list[str]) -> list[str]:
    try:
        from eval.report import short_names

        return short_names(names)
    except Exception:  # noqa: BLE001 - the page works without the report module
        return names
