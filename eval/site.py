"""The leaderboard as one static, self-contained web page: ``<out>/index.html``.

``write_site(out_dir)`` reads ``leaderboard.json`` of an existing results folder (written by
``smc-eval leaderboard --out DIR``), the recorded traces in ``<out>/cache/`` and, where present,
``<out>/trajectories/<task key>.npz`` (:mod:`eval.trajectories`), and writes ``index.html``:

* no server, no network: everything (tables, inline SVG plots, CSS, ~150 lines of JavaScript)
  is inside the page, which opens from the file system (``file://``); links to the sibling
  result files are relative and percent-escaped (``#`` of seed names like
  ``cartpole/residual#0`` never starts a fragment);
* the protocol header (commit, package version, seeds, suites and versions, date);
* per env and suite: the ranking as an HTML ``<table>`` (every entry of the leaderboard, the
  per-seed entries ``<name>#<k>`` of a learned entry as rows under their group row), then per
  scenario a metrics table; every column sorts on a click of its header; entries filter by
  kind (SMC baseline, residual RL, pure RL, user checkpoint) and each suite by scenario;
* per scenario with a recorded episode: error, control (chattering controllers as min/max
  bands under the others), disturbance (when recorded) and, for the USV, x-y paths (when
  recorded), entries overlaid in the Okabe-Ito palette with distinct dash patterns, episodes
  that ended early (falls) marked with an x at their last sample.

Without JavaScript the page is still complete (the tables and plots are plain HTML/SVG);
sorting and filtering need it. ``python -m eval.site --out DIR`` is the command line.

Traces are taken from cache entries only when the episode they record is the one in
``leaderboard.json`` (same env, suite and version, scenario, entry, seed, and the same
metrics): a cache left over from other code is never plotted as the current results.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from eval import site_svg as S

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
    a = abs(x)
    if a >= 1e5 or a < 1e-3:
        m, ex = f"{x:.{digits - 1}e}".split("e")
        return f"{m}×10<sup>{int(ex)}</sup>"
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


# ------------------------------------------------------------------------------ traces
@dataclass
class Trace:
    entry: str
    seed: int
    t: np.ndarray
    e: np.ndarray  # (N, ne) error
    e_labels: list[str]
    tu: np.ndarray
    u: np.ndarray  # (M, nu)
    u_labels: list[str]
    d: np.ndarray | None = None
    d_labels: list[str] = field(default_factory=list)
    xy: np.ndarray | None = None
    xy_labels: list[str] = field(default_factory=list)
    xy_ref: np.ndarray | None = None
    ended_early: bool = False
    source: str = ""


def _same_metrics(a: dict, b: dict) -> bool:
    keys = set(a) & set(b)
    if not keys:
        return False
    for k in keys:
        x, y = num(a[k]), num(b[k])
        if x is None and y is None:
            continue
        if x is None or y is None:
            return False
        if math.isnan(x) and math.isnan(y):
            continue
        if x != y and not (math.isfinite(x) and abs(x - y) <= 1e-9 * max(abs(x), abs(y), 1e-300)):
            return False
    return True


def _episode(lb_env: dict, suite: str, scen: str, entry: str, seed: int) -> dict | None:
    try:
        eps = lb_env["suites"][suite]["scenarios"][scen]["entries"][entry]["episodes"]
    except (KeyError, TypeError):
        return None
    return next((e for e in eps if e.get("seed") == seed), None)


def _trace_from_cache(tr: dict, entry: str, seed: int) -> Trace:
    t = np.asarray(tr["t"], dtype=np.float64)
    y = np.asarray(tr["y"], dtype=np.float64).reshape(t.size, -1)
    r = np.asarray(tr["r"], dtype=np.float64).reshape(t.size, -1)
    tu = np.asarray(tr.get("tu") or [], dtype=np.float64)
    u = np.asarray(tr.get("u") or [], dtype=np.float64).reshape(tu.size, -1) if tu.size else np.zeros((0, 0))
    return Trace(entry=entry, seed=seed, t=t, e=y - r, e_labels=list(tr.get("ylabels") or tr.get("names") or []),
                 tu=tu, u=u, u_labels=list(tr.get("ulabels") or []), source="cache")


def _trace_from_npz(path: Path, entry: str, seed: int) -> Trace | None:
    from eval import trajectories

    try:
        z = trajectories.load(path)
    except (OSError, ValueError, KeyError):
        return None
    d = z.disturbance if z.disturbance.size else None
    return Trace(entry=entry, seed=seed, t=z.t, e=z.error, e_labels=z.error_labels, tu=z.t, u=z.control,
                 u_labels=z.control_labels, d=d, d_labels=z.disturbance_labels, xy=z.xy, xy_labels=z.xy_labels,
                 xy_ref=z.xy_ref, ended_early=z.terminated, source="npz")


def collect_traces(out: Path, lb: dict) -> dict[tuple[str, str, str], dict[str, Trace]]:
    """(env_id, suite, scenario) -> {entry: Trace} of the episodes recorded for this
    leaderboard (see the module docstring for how stale cache entries are left out)."""
    found: dict[tuple[str, str, str], dict[str, tuple[float, Trace]]] = {}
    envs = lb.get("envs", {})

    def accept(task: dict, metrics: dict | None, mtime: float, make) -> None:
        env = envs.get(task.get("env_id"))
        if not env or env.get("status") != "ok":
            return
        suite, scen, entry, seed = task.get("suite"), task.get("scenario"), task.get("entry"), task.get("seed")
        s = env.get("suites", {}).get(suite)
        if not s or s.get("suite_version") != task.get("suite_version", s.get("suite_version")):
            return
        ep = _episode(env, suite, scen, entry, seed)
        if ep is None or ep.get("status") != "ok":
            return
        if metrics is not None and not _same_metrics(ep.get("metrics", {}), metrics):
            return
        tr = make()
        if tr is None:
            return
        if num(ep.get("metrics", {}).get("success")) == 0.0:
            tr.ended_early = True
        slot = found.setdefault((task["env_id"], suite, scen), {})
        old = slot.get(entry)
        seeds = s["scenarios"][scen].get("seeds") or [seed]
        # the scenario's first seed first (entries compared on one episode), then a trajectory
        # file over a cache trace, then the newest
        rank = (seed == seeds[0], tr.source == "npz", mtime)
        if old is None or rank > old[0]:
            slot[entry] = (rank, tr)

    cache = out / "cache"
    tasks_by_key: dict[str, tuple[dict, dict]] = {}
    if cache.is_dir():
        for f in sorted(cache.glob("*.json")):
            try:
                raw = f.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError):
                continue
            if '"trace"' not in raw:
                continue
            try:
                d = json.loads(raw)
            except (json.JSONDecodeError, RecursionError):
                continue
            if not isinstance(d, dict) or d.get("status") != "ok" or not isinstance(d.get("task"), dict):
                continue
            task, metrics = d["task"], d.get("metrics") or {}
            tasks_by_key[f.stem] = (task, metrics)
            tr = d.get("trace")
            if isinstance(tr, dict) and tr.get("t"):
                try:
                    accept(task, metrics, f.stat().st_mtime,
                           lambda tr=tr, task=task: _trace_from_cache(tr, task["entry"], task["seed"]))
                except (KeyError, ValueError, TypeError):
                    continue
    tdir = out / "trajectories"
    if tdir.is_dir():
        from eval import trajectories

        for f in sorted(tdir.glob("*.npz")):
            key = f.stem
            if key in tasks_by_key:
                task, metrics = tasks_by_key[key]
            else:
                try:
                    meta = trajectories.load(f).meta
                except (OSError, ValueError, KeyError):
                    continue
                task, metrics = meta, None
                if not all(k in task for k in ("env_id", "suite", "scenario", "entry", "seed")):
                    continue
            accept(task, metrics, f.stat().st_mtime,
                   lambda f=f, task=task: _trace_from_npz(f, task["entry"], task["seed"]))
    return {k: {e: v[1] for e, v in sorted(d.items())} for k, d in found.items()}


# ------------------------------------------------------------------------------- tables
def _split_label(label: str) -> tuple[str, str]:
    m = re.match(r"^(.*?)\s*\[(.*)\]\s*$", label or "")
    return (m.group(1), m.group(2)) if m else (label, "")


def _cell(v: float | None, ci: float | None = None, n: int = 0, extra_cls: str = "", title: str = "") -> str:
    sv = "" if v is None or math.isnan(v) else ("Infinity" if v == math.inf else repr(float(v)))
    txt = fmt(v)
    tip = title
    if ci is not None and v is not None and math.isfinite(v):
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
        cells = [_cell(num(r.get("score")), *_score_ci(per, primary))]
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
           f"score; ± is the 95% confidence interval of the mean where there are several episodes.")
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


# -------------------------------------------------------------------------------- plots
def _style(env: dict) -> dict[str, tuple[str, str]]:
    """entry -> (colour, dash): one colour per group (base name), in the env's entry order;
    seed rows of a group get the group's colour and their own dash."""
    bases: list[str] = []
    for e in env.get("entries", []):
        b = base_name(e)
        if b not in bases:
            bases.append(b)
    out = {}
    seeds_seen: dict[str, int] = {}
    for e in env.get("entries", []):
        b = base_name(e)
        i = bases.index(b)
        if e == b:
            out[e] = (S.PALETTE[i % len(S.PALETTE)], S.DASHES[i % len(S.DASHES)])
        else:
            k = seeds_seen.get(b, 0)
            seeds_seen[b] = k + 1
            out[e] = (S.PALETTE[i % len(S.PALETTE)], S.DASHES[(k + 1) % len(S.DASHES)])
    return out


def _thin(x: np.ndarray, y: np.ndarray, n: int = LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    if x.size <= n:
        return x, y
    idx = np.unique(np.round(np.linspace(0, x.size - 1, n)).astype(int))
    return x[idx], y[idx]


def _use_log(arrays: list[np.ndarray]) -> bool:
    a = np.concatenate([np.abs(x[np.isfinite(x)]) for x in arrays]) if arrays else np.zeros(0)
    a = a[a > 0]
    if a.size < 10:
        return False
    return float(a.max()) / max(float(np.percentile(a, 5)), 1e-300) > 100.0


def _chattering(traces: dict[str, Trace], sc: dict) -> set[str]:
    cis = {}
    for e, tr in traces.items():
        ep = next((x for x in sc.get("entries", {}).get(e, {}).get("episodes", []) if x.get("seed") == tr.seed), None)
        v = num((ep or {}).get("metrics", {}).get("ci"))
        if v is None and tr.u.size > 1:
            dt = np.diff(tr.tu)
            v = float(np.sum(np.abs(np.diff(tr.u, axis=0))) / max(float(np.sum(dt)), 1e-12))
        if v is not None and math.isfinite(v):
            cis[e] = v
    if len(cis) < 2:
        return set()
    med = float(np.median(list(cis.values())))
    return {e for e, v in cis.items() if med > 0 and v >= CHATTER_FACTOR * med}


def scenario_plots(env: dict, suite: str, scen: str, sc: dict, traces: dict[str, Trace], kinds: dict[str, str],
                   order: list[str], uid: str) -> str:
    style = _style(env)
    ents = [e for e in order if e in traces] + [e for e in traces if e not in order]
    chat = _chattering(traces, sc)
    first = traces[ents[0]]
    panels: list[str] = []
    n_e = first.e.shape[1]
    plant = env.get("plant", "")
    t_end = max(float(tr.t[-1]) for tr in traces.values() if tr.t.size)

    def early(tr: Trace) -> bool:
        return tr.ended_early or (tr.t.size > 0 and float(tr.t[-1]) < t_end - 1e-9 - 0.02 * t_end)

    def series(e: str, x, y, band: bool = False, mark: bool = False) -> S.Series:
        col, dash = style.get(e, (S.PALETTE[0], ""))
        xx, yy = (np.asarray(x), np.asarray(y)) if band else _thin(np.asarray(x), np.asarray(y))
        return S.Series(label=e, x=xx, y=yy, color=col, dash=dash, band=band, kind=kinds.get(e, "user"), entry=e,
                        marker_end=mark and early(traces[e]))

    for c in range(n_e):
        lab = first.e_labels[c] if c < len(first.e_labels) else f"e{c + 1}"
        name, unit = _split_label(lab)
        arrs = [traces[e].e[:, c] for e in ents if traces[e].e.shape[1] > c]
        log = _use_log(arrs)
        ser = []
        for e in ents:
            tr = traces[e]
            if tr.e.shape[1] <= c:
                continue
            y = np.abs(tr.e[:, c]) if log else tr.e[:, c]
            ser.append(series(e, tr.t, y, mark=True))
        is_err = plant == "usv" or name.startswith("z")
        ttl = f"error {name}" if not is_err else f"formation error {name}"
        ylab = (f"|e| [{unit}]" if log else f"e [{unit}]") if unit else ("|e|" if log else "e")
        panels.append(("error", S.render(S.Panel(title=ttl, xlabel="time t [s]", ylabel=ylab, series=ser, log=log,
                                                 note="log scale" if log else ("" if is_err else "e = y − r")),
                                           uid=f"{uid}e{c}")))
    n_u = first.u.shape[1] if first.u.ndim == 2 else 0
    for c in range(n_u):
        lab = first.u_labels[c] if c < len(first.u_labels) else f"u{c + 1}"
        name, unit = _split_label(lab)
        ser = []
        for e in ents:
            tr = traces[e]
            if tr.u.ndim != 2 or tr.u.shape[1] <= c or tr.tu.size != tr.u.shape[0]:
                continue
            ser.append(series(e, tr.tu, tr.u[:, c], band=e in chat, mark=True))
        note = "bands: min–max of chattering controllers" if any(s.band for s in ser) else ""
        panels.append(("control", S.render(S.Panel(title=f"control {name}", xlabel="time t [s]",
                                                   ylabel=f"{name} [{unit}]" if unit else name, series=ser, note=note),
                                           uid=f"{uid}u{c}")))
    with_d = [e for e in ents if traces[e].d is not None and traces[e].d.size]
    if with_d:
        tr0 = traces[with_d[0]]
        for c in range(tr0.d.shape[1]):
            lab = tr0.d_labels[c] if c < len(tr0.d_labels) else f"d{c + 1}"
            name, unit = _split_label(lab)
            ser = [series(e, traces[e].t, traces[e].d[:, c]) for e in with_d if traces[e].d.shape[1] > c]
            panels.append(("disturbance", S.render(S.Panel(title=f"disturbance {name}", xlabel="time t [s]",
                                                           ylabel=f"{name} [{unit}]" if unit else name, series=ser),
                                                   uid=f"{uid}d{c}")))
    with_xy = [e for e in ents if traces[e].xy is not None]
    if with_xy:
        ser = []
        for e in with_xy:
            tr = traces[e]
            col, dash = style.get(e, (S.PALETTE[0], ""))
            labels = tr.xy_labels or [f"vessel {i}" for i in range(tr.xy.shape[1])]
            for v in range(tr.xy.shape[1]):
                is_leader = labels[v].lower().startswith("leader")
                if is_leader and e != with_xy[0]:
                    continue  # the leader's path is the same for every entry
                x, y = _thin(tr.xy[:, v, 0], tr.xy[:, v, 1])
                ser.append(S.Series(label=f"{labels[v]}" + ("" if is_leader else f" ({e})"), x=x, y=y,
                                    color="#000000" if is_leader else col, dash="" if is_leader else dash,
                                    width=2.4 if is_leader else 1.4, kind="" if is_leader else kinds.get(e, "user"),
                                    entry="" if is_leader else e, marker_end=(not is_leader) and early(tr)))
        panels.append(("paths", S.render(S.Panel(title="paths in the plane (leader: thick black)", xlabel="x [m]",
                                                 ylabel="y [m]", series=ser, equal_aspect=True, width=460, height=340),
                                         uid=f"{uid}xy")))
    legend = []
    for e in ents:
        col, dash = style.get(e, (S.PALETTE[0], ""))
        tr = traces[e]
        if e in chat:
            sw = f'<rect x="1" y="3" width="26" height="8" fill="{col}" fill-opacity="0.25" stroke="{col}"/>'
        else:
            d = f' stroke-dasharray="{dash}"' if dash else ""
            sw = f'<line x1="1" y1="7" x2="27" y2="7" stroke="{col}" stroke-width="2.2"{d}/>'
        fell = f' <span class="fell">✕ ended at t = {float(tr.t[-1]):.3g} s</span>' if early(tr) else ""
        band = ' <span class="muted">(chattering: band)</span>' if e in chat else ""
        legend.append(f'<li data-kind="{kinds.get(e, "user")}" data-entry="{_e(e)}"><svg width="28" height="14" '
                      f'aria-hidden="true">{sw}</svg><code>{_e(e)}</code>{band}{fell}</li>')
    seeds = sorted({tr.seed for tr in traces.values()})
    src = sorted({tr.source for tr in traces.values()})
    grp_order = {"paths": 0, "error": 1, "control": 2, "disturbance": 3}
    panels.sort(key=lambda gp: grp_order[gp[0]])
    groups_html = ['<div class="plots">' + "".join(f'<figure class="panel" data-group="{g}">{p}</figure>'
                                                   for g, p in panels) + "</div>"]
    missing = []
    if not with_d:
        missing.append("disturbance")
    if plant == "usv" and not with_xy:
        missing.append("paths in the plane")
    miss = (f'<p class="muted small">Not recorded in this results folder: {", ".join(missing)} (needs '
            f'<code>trajectories/&lt;task key&gt;.npz</code>).</p>') if missing else ""
    return (f'<div class="traj"><h4>Trajectories on <code>{_e(scen)}</code> <span class="muted">(seed '
            f'{_e(", ".join(map(str, seeds)))}, from {_e(" and ".join(src))})</span></h4>'
            f'<ul class="legend">{"".join(legend)}</ul>{"".join(groups_html)}{miss}</div>')


# --------------------------------------------------------------------------------- page
CSS = r"""
:root{--fg:#1b1f24;--muted:#57606a;--bg:#fff;--panel:#f6f8fa;--line:#d0d7de;--accent:#0072B2;
--smc:#0072B2;--residual:#D55E00;--rl:#009E73;--user:#CC79A7;}
*{box-sizing:border-box}
html{-webkit-text-size-adjust:100%}
body{margin:0;font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"Noto Sans","DejaVu Sans",sans-serif;color:var(--fg);background:var(--bg)}
header.top{background:#0b3d5c;color:#fff;padding:14px 20px 12px}
header.top .inner{max-width:1240px;margin:0 auto;display:flex;flex-wrap:wrap;justify-content:space-between;align-items:flex-end;gap:6px 20px}
header.top h1{margin:0 0 2px;font-size:1.55rem;letter-spacing:.01em}
header.top p{margin:0;color:#d7e6f0;font-size:.92rem}
header.top code{color:#fff}
header.top a{color:#fff;font-weight:600;margin-left:6px}
main{max-width:1240px;margin:0 auto;padding:0 20px 40px}
.quick{margin:12px 0 0;padding:6px 12px;border-left:4px solid #E69F00;background:#fdf6e3;font-size:.9rem}
.proto{display:grid;grid-template-columns:repeat(auto-fill,minmax(150px,1fr));gap:4px 16px;margin:10px 0 2px;padding:8px 14px;background:var(--panel);border:1px solid var(--line);border-radius:8px;font-size:.88rem}
.proto div{min-width:0}.proto dt{font-size:.68rem;text-transform:uppercase;letter-spacing:.04em;color:var(--muted)}
.proto dd{margin:0;overflow-wrap:anywhere}
p.rule{margin:2px 0 8px;font-size:.8rem}
.cards{display:grid;grid-template-columns:repeat(auto-fill,minmax(270px,1fr));gap:10px;margin:8px 0 10px}
.card{overflow:hidden;border:1px solid var(--line);border-radius:8px;padding:8px 10px 6px;background:#fff;box-shadow:0 1px 2px rgba(0,0,0,.04)}
.card h3{margin:0 0 2px;font-size:.98rem}.card h3 a{color:var(--fg);text-decoration:none}.card h3 a:hover{text-decoration:underline}
table.glance{font-size:.84rem;table-layout:auto;width:100%}
.card .k{font-size:.7rem;padding:0 5px}
.sr{position:absolute;width:1px;height:1px;overflow:hidden;clip:rect(0 0 0 0)}
.card h3 .paper{display:block;font-weight:normal;font-size:.8rem;color:var(--muted)}table.glance caption{padding:0 0 4px;font-size:.76rem}
table.glance th,table.glance td{padding:3px 3px}
table.glance thead th{padding:3px 5px;background:none;font-size:.76rem;color:var(--muted);font-weight:600}
table.glance th.num{text-align:right}
table.glance .partial{color:#8a3b12;font-weight:700}
.toolbar{position:sticky;top:0;z-index:5;display:flex;flex-wrap:wrap;gap:6px 16px;align-items:center;background:rgba(255,255,255,.96);border-bottom:1px solid var(--line);padding:8px 0;margin-bottom:6px}
.toolbar fieldset{border:0;margin:0;padding:0;display:flex;flex-wrap:wrap;gap:4px 12px;align-items:center}
.toolbar legend{float:left;font-weight:600;margin-right:6px}
.toolbar label{white-space:nowrap;cursor:pointer}
nav.envs{display:flex;flex-wrap:wrap;gap:4px 14px;font-size:.92rem}
nav.envs a{color:var(--accent)}
section.env,section.suite{scroll-margin-top:92px}
section.env{margin-top:26px;border-top:3px solid #0b3d5c;padding-top:4px}
section.env>h2{margin:.3em 0 .1em;font-size:1.35rem}
section.suite{margin:18px 0 8px}
section.suite>h3{margin:.2em 0;font-size:1.12rem;display:flex;flex-wrap:wrap;gap:4px 14px;align-items:baseline}
.muted{color:var(--muted)}.small{font-size:.85rem}
.scenlist{margin:.2em 0 .6em;padding-left:1.2em;font-size:.9rem;color:var(--muted)}
.scenfilter{font-size:.92rem;font-weight:normal}
select{font:inherit;padding:2px 4px}
.tablewrap{overflow-x:auto;border:1px solid var(--line);border-radius:8px;margin:2px 0 12px}
p.tcap{margin:6px 0 0;color:var(--muted);font-size:.84rem}
table.sortable th.entry{position:sticky;left:0;background:#fff;z-index:1}
table.sortable thead th.c-entry{position:sticky;left:0;z-index:2;background:var(--panel)}
table.sortable tr.child th.entry{background:#fafbfc}
table{border-collapse:collapse;width:100%;font-size:.9rem}
caption{caption-side:top;text-align:left;padding:6px 10px;color:var(--muted);font-size:.84rem}
th,td{padding:5px 9px;border-top:1px solid #eaeef2;text-align:left;vertical-align:top}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
thead th{background:var(--panel);border-top:0;border-bottom:1px solid var(--line);white-space:nowrap;vertical-align:bottom;padding:0}
thead th button.sort{all:unset;cursor:pointer;display:block;padding:6px 9px;font-weight:600}
thead th button.sort:focus-visible{outline:2px solid var(--accent);outline-offset:-2px}
thead th .unit{display:block;font-weight:normal;font-size:.78rem;color:var(--muted)}
thead th small{font-weight:normal;color:var(--muted)}
th[aria-sort=ascending] .arrow::after{content:" ▲";font-size:.7em}
th[aria-sort=descending] .arrow::after{content:" ▼";font-size:.7em}
tbody tr:hover{background:#f3f7fb}
th.entry{font-weight:normal;white-space:nowrap}
th.entry code{font-size:.88rem}
tr.group th.entry code{font-weight:600}
tr.child th.entry{padding-left:34px}
tr.child td,tr.child th{background:#fafbfc;font-size:.86rem;border-top-style:dashed}
tr.failed td,tr.failed th{color:#8a3b12}
tbody.collapsed tr.child{display:none}
button.toggle{font:inherit;border:1px solid var(--line);background:#fff;border-radius:4px;width:1.6em;padding:0;cursor:pointer;line-height:1.2}
.nseeds{font-size:.76rem;color:var(--muted)}
.ci{color:var(--muted);font-size:.82em}
td.rank{font-weight:700}
td.status{font-size:.82rem;max-width:22em;overflow:hidden;text-overflow:ellipsis;white-space:nowrap}
td.status.ok{color:#1a7f37}td.status.bad{color:#8a3b12}
td.succ.partial{color:#8a3b12;font-weight:600}
.k{display:inline-block;padding:0 7px;border-radius:10px;font-size:.78rem;white-space:nowrap;border:1px solid}
.k-smc{color:#005a8c;border-color:var(--smc);background:#e6f1f8}
.k-residual{color:#9a3f00;border-color:var(--residual);background:#fbeee5}
.k-rl{color:#006b4f;border-color:var(--rl);background:#e5f5f0}
.k-user{color:#8d3f70;border-color:var(--user);background:#f8edf4}
details.scen{margin:8px 0;border-left:3px solid var(--line);padding-left:12px}
details.scen>summary{cursor:pointer;font-weight:600;padding:3px 0}
.traj h4{margin:10px 0 4px;font-size:1rem}
.traj h5{margin:8px 0 2px;font-size:.85rem;text-transform:uppercase;letter-spacing:.05em;color:var(--muted)}
ul.legend{list-style:none;padding:0;margin:4px 0;display:flex;flex-wrap:wrap;gap:4px 18px;font-size:.86rem}
ul.legend li{display:flex;align-items:center;gap:6px}
.fell{color:#8a3b12;font-weight:600}
.plots{display:grid;grid-template-columns:repeat(auto-fill,minmax(370px,1fr));gap:10px}
sup{line-height:0;font-size:.72em}
figure.panel[data-group=paths]{grid-row:span 2}
figure.panel{margin:0;background:#fff;border:1px solid var(--line);border-radius:6px;padding:2px}
svg.plot{display:block;width:100%;height:auto;font-family:system-ui,"DejaVu Sans",sans-serif}
svg.plot .frame{fill:#fff;stroke:#8c959f;stroke-width:.8}
svg.plot .grid{stroke:#e4e8ec;stroke-width:.7}
svg.plot .zero{stroke:#8c959f;stroke-width:.8;stroke-dasharray:3 2}
svg.plot .tick{font-size:11.5px;fill:#424a53}
svg.plot .alabel{font-size:12.5px;fill:#1b1f24}
svg.plot .ptitle{font-size:13px;font-weight:600;fill:#1b1f24}
svg.plot .pnote{font-size:11px;fill:#57606a}
.hidden-kind{display:none!important}
svg .hidden-kind{display:none}
.hidden-scen{display:none!important}
footer{max-width:1240px;margin:0 auto;padding:14px 20px 30px;color:var(--muted);font-size:.85rem;border-top:1px solid var(--line)}
footer a,main a{color:var(--accent)}
@media (max-width:700px){
 body{font-size:14px} main{padding:0 10px 30px} header.top{padding:14px 12px}
 header.top h1{font-size:1.3rem}
 .plots{grid-template-columns:1fr}
 th,td{padding:4px 6px} thead th button.sort{padding:5px 6px}
 td.status{max-width:12em}
 .toolbar{position:static}
 .proto{grid-template-columns:1fr 1fr;padding:8px 10px}
}
@media print{.toolbar{position:static}}
"""

JS = r"""
(function(){
'use strict';
function val(row, col){
  var c = row.children[col]; if(!c) return null;
  var v = c.getAttribute('data-v'); if(v===null) v = c.textContent.trim();
  return v;
}
function cmp(a, b, type, dir){
  var ea = (a===null || a===''), eb = (b===null || b==='');
  if(ea || eb) return ea && eb ? 0 : (ea ? 1 : -1);  /* empty cells last, whatever the direction */
  var r;
  if(type==='num'){ r = parseFloat(a) - parseFloat(b); if(isNaN(r)) r = 0; }
  else r = a.localeCompare(b);
  return dir * r;
}
function sortTable(table, col, dir){
  var th = table.tHead.rows[0].children[col], type = th.getAttribute('data-type') || 'num';
  var bodies = Array.prototype.slice.call(table.tBodies);
  bodies.forEach(function(tb){  /* a group's seed rows stay under it, sorted among themselves */
    var rows = Array.prototype.slice.call(tb.rows), head = rows[0], kids = rows.slice(1);
    if(!kids.length || !head.classList.contains('group')) return;
    kids.sort(function(x, y){ return cmp(val(x,col), val(y,col), type, dir); });
    kids.forEach(function(r){ tb.appendChild(r); });
  });
  bodies.sort(function(x, y){ return cmp(val(x.rows[0],col), val(y.rows[0],col), type, dir); });
  bodies.forEach(function(tb){ table.appendChild(tb); });
  Array.prototype.forEach.call(table.tHead.rows[0].children, function(h){ h.setAttribute('aria-sort','none'); });
  th.setAttribute('aria-sort', dir > 0 ? 'ascending' : 'descending');
}
document.querySelectorAll('table.sortable').forEach(function(table){
  var ths = table.tHead.rows[0].children;
  Array.prototype.forEach.call(ths, function(th, i){
    var b = th.querySelector('button.sort'); if(!b) return;
    b.addEventListener('click', function(){
      var cur = th.getAttribute('aria-sort');
      sortTable(table, i, cur === 'ascending' ? -1 : 1);
    });
  });
});
document.querySelectorAll('button.toggle').forEach(function(b){
  b.addEventListener('click', function(){
    var tb = b.closest('tbody'); var open = !tb.classList.toggle('collapsed');
    b.setAttribute('aria-expanded', open ? 'true' : 'false'); b.textContent = open ? '\u25BE' : '\u25B8';
  });
});
function applyKinds(){
  var on = {};
  document.querySelectorAll('input.kind-filter').forEach(function(c){ on[c.value] = c.checked; });
  document.querySelectorAll('[data-kind]').forEach(function(el){
    var k = el.getAttribute('data-kind'); if(!k || !(k in on)) return;
    el.classList.toggle('hidden-kind', !on[k]);
  });
  document.querySelectorAll('.kind-count').forEach(function(el){
    var tables = el.closest('section.suite').querySelectorAll('table.rank tbody tr');
    var n = 0; tables.forEach(function(r){ if(!r.classList.contains('hidden-kind') && !r.closest('.hidden-kind')) n++; });
    el.textContent = n + ' of ' + tables.length + ' rows shown';
  });
}
document.querySelectorAll('input.kind-filter').forEach(function(c){ c.addEventListener('change', applyKinds); });
document.querySelectorAll('select.scen-filter').forEach(function(s){
  s.addEventListener('change', function(){
    var sec = s.closest('section.suite'), v = s.value;
    sec.querySelectorAll('[data-scenario]').forEach(function(el){
      el.classList.toggle('hidden-scen', v !== '' && el.getAttribute('data-scenario') !== v);
    });
  });
});
applyKinds();
document.documentElement.classList.add('js');
})();
"""


def _protocol_html(lb: dict, out: Path) -> str:
    p = lb.get("protocol", {})
    seeds = p.get("seeds", {})
    tr = seeds.get("training_seed_range")
    commit = str(p.get("commit", ""))
    eps = "protocol defaults" if p.get("episodes_arg") is None else str(p.get("episodes_arg"))
    if p.get("quick"):
        eps = "1 (quick)"
    wall = f" in {p['wall_time_s']} s" if p.get("wall_time_s") is not None else ""
    items = [
        ("git commit", f'<code title="{_e(commit)}">{_e(commit[:12])}</code>'),
        ("package", _e(p.get("package_version", ""))),
        ("suites", _e(p.get("suite", ""))),
        ("seeds / stochastic scenario", _e(eps)),
        ("seeds", _e(f"paper {seeds.get('paper', '')}, held-out {seeds.get('heldout', '')}").replace(" + i", "+i")),
        ("training seeds", _e(f"{tr[0]}–{tr[1]} (never evaluated)" if isinstance(tr, list) and len(tr) == 2 else "")),
        ("episodes", _e(f"{p.get('n_episodes', '')}{wall}") + (f" ({_e(p.get('n_cached'))} cached)" if p.get("n_cached") else "")),
    ]
    body = "".join(f"<div><dt>{a}</dt><dd>{b}</dd></div>" for a, b in items)
    rule = p.get("ranking", "")
    return (f'<dl class="proto" aria-label="protocol">{body}</dl>'
            + (f'<p class="small muted rule">Ranking {_e(rule)}.</p>' if rule else ""))


def _title_html(title: str) -> str:
    """``Plant (paper)`` -> the plant, then the paper on its own muted line."""
    t = str(title)
    if " (" in t and t.endswith(")"):
        head, paper = t.split(" (", 1)
        return f'{_e(head)}<span class="paper">{_e(paper[:-1])}</span>'
    return _e(t)


def _glance(envs: dict, registered: set[str] | None) -> str:
    """One card per env: the ranking of its paper suite (or first suite), compact."""
    cards = []
    short = {"smc": "SMC", "residual": "residual", "rl": "RL", "user": "user"}
    for env_id, env in envs.items():
        if env.get("status") != "ok" or not env.get("suites"):
            continue
        plant = env.get("plant", "")
        suite, s = _suites(env)[0]
        rows = []
        for r in s.get("ranking", []):
            if "#" in r["entry"]:
                continue  # seed rows: in the full table
            k = entry_kind(r["entry"], plant, registered)
            rk = "–" if r.get("rank") is None else (f"{r['rank']}=" if r.get("tie") else str(r["rank"]))
            n_ep, n_s = int(r.get("n_episodes") or 0), int(r.get("n_success") or 0)
            bad = ' class="partial"' if n_s < n_ep else ""
            rows.append(f'<tr data-kind="{k}"><td class="num rank">{rk}</td><td><code>{_e(r["entry"].split("/", 1)[-1])}</code>'
                        f'</td><td><span class="k k-{k}">{short[k]}</span></td><td class="num">{fmt(num(r.get("score")), 3)}</td>'
                        f'<td class="num"><span{bad}>{n_s}/{n_ep}</span></td></tr>')
        cards.append(
            f'<article class="card"><h3><a href="#{slug("suite", plant, suite)}">{_title_html(env.get("title", env_id))}</a></h3>'
            f'<table class="glance"><caption>{_e(suite)} suite · mean <code>{_e(env.get("primary", ""))}</code> '
            f'[{_e(env.get("primary_unit", ""))}] · lower is better</caption>'
            f'<thead><tr><th scope="col">#</th><th scope="col">entry</th><th scope="col"><span class="sr">kind</span></th>'
            f'<th scope="col" class="num">score</th><th scope="col" class="num">success</th></tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table></article>')
    return f'<section class="glance" aria-label="overview"><div class="cards">{"".join(cards)}</div></section>' if cards else ""


def build_page(out: Path, lb: dict, traces: dict | None = None, registered: set[str] | None = None) -> str:
    traces = traces if traces is not None else {}
    envs = lb.get("envs", {})
    kinds_present: set[str] = set()
    nav, sections = [], []
    for env_id, env in envs.items():
        plant = env.get("plant", "")
        eid = slug("env", plant or env_id)
        nav.append(f'<a href="#{eid}">{_e((env.get("title") or env_id).split(" (")[0])}</a>')
        head = (f'<section class="env" id="{eid}" data-env="{_e(env_id)}"><h2>{_e(env.get("title", env_id))} '
                f'<code class="muted small">{_e(env_id)}</code></h2>')
        if env.get("status") != "ok":
            sections.append(head + f'<p class="bad">Not evaluated: {_e(env.get("status"))}</p></section>')
            continue
        entries = list(env.get("entries", []))
        for s in env.get("suites", {}).values():
            for r in s.get("ranking", []):
                if r["entry"] not in entries:
                    entries.append(r["entry"])
        kinds = {e: entry_kind(e, plant, registered) for e in entries}
        kinds_present.update(kinds.values())
        parts = [head, f'<p class="small">Primary metric <code>{_e(env.get("primary"))}</code>: '
                       f'{_e(env.get("primary_definition", ""))}. Lower is better.</p>']
        for suite, s in _suites(env):
            sid = slug("suite", plant, suite)
            scen = list(s.get("scenarios", {}))
            opts = "".join(f'<option value="{_e(x)}">{_e(x)}</option>' for x in scen)
            parts.append(
                f'<section class="suite" id="{sid}" data-env="{_e(env_id)}" data-suite="{_e(suite)}">'
                f'<h3>Suite <code>{_e(suite)}</code> <span class="muted small">{_e(s.get("suite_version", ""))}</span>'
                f'<label class="scenfilter">scenario <select class="scen-filter" aria-label="scenario filter for '
                f'{_e(env_id)} {_e(suite)}"><option value="">all scenarios</option>{opts}</select></label>'
                f'<span class="kind-count muted small" aria-live="polite"></span></h3>')
            li = "".join(
                f'<li><code>{_e(x)}</code> v{_e(sc.get("version", ""))}: '
                f'{"stochastic" if sc.get("stochastic") else "deterministic"}, seeds {_e(_seeds(sc.get("seeds", [])))}</li>'
                for x, sc in s.get("scenarios", {}).items())
            miss = s.get("missing_scenarios") or []
            if miss:
                li += f'<li>not yet available: {_e(", ".join(miss))}</li>'
            parts.append(f'<ul class="scenlist">{li}</ul>')
            parts.append(ranking_table(env, suite, s, kinds, slug("rank", plant, suite)))
            order = [r["entry"] for r in s.get("ranking", [])]
            for x, sc in s.get("scenarios", {}).items():
                tr = traces.get((env_id, suite, x)) or {}
                what = "metrics and trajectories" if tr else "metrics"
                parts.append(f'<details class="scen"{" open" if tr else ""} data-scenario="{_e(x)}" '
                             f'id="{slug("scen", plant, suite, x)}"><summary>Scenario <code>{_e(x)}</code> '
                             f'<span class="muted small">{what}</span></summary>')
                parts.append(scenario_table(env, suite, x, sc, kinds, order, slug("tab", plant, suite, x)))
                if tr:
                    parts.append(scenario_plots(env, suite, x, sc, tr, kinds, order, uid=slug("p", plant, suite, x)))
                parts.append("</details>")
            parts.append("</section>")
        plots = sorted((out / "plots").glob(f"{plant}_*.png")) if (out / "plots").is_dir() else []
        if plots:
            parts.append('<p class="small muted">Static figures: ' + " · ".join(
                f'<a href="{href("plots/" + p.name)}">{_e(p.name)}</a>' for p in plots) + "</p>")
        parts.append("</section>")
        sections.append("".join(parts))
    boxes = "".join(
        f'<label><input type="checkbox" class="kind-filter" value="{k}" checked> <span class="k k-{k}">{_e(v)}</span></label>'
        for k, v in KINDS.items())
    p = lb.get("protocol", {})
    sub = (f'Sliding-mode controllers from four papers against residual and pure RL · commit '
           f'<code>{_e(str(p.get("commit", ""))[:12])}</code> · {_e(p.get("date", ""))}')
    files = [f for f in ("leaderboard.md", "leaderboard.csv", "leaderboard.json") if (out / f).is_file()]
    links = " ".join(f'<a href="{href(f)}">{_e(f.split(".")[-1])}</a>' for f in files)
    quick = ('<p class="quick" role="note"><strong>Quick run</strong>: one seed per scenario and shortened horizons, '
             'a smoke test of the pipeline, not the benchmark.</p>') if p.get("quick") else ""
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; "
        "script-src 'unsafe-inline'; img-src data:\">"
        f"<title>smc-gym leaderboard</title><style>{CSS}</style></head><body>"
        f'<header class="top"><div class="inner"><div><h1>smc-gym leaderboard</h1><p>{sub}</p></div>'
        + (f'<p class="files">data: {links}</p>' if links else "") + '</div></header><main>'
        f"{quick}{_protocol_html(lb, out)}{_glance(envs, registered)}"
        f'<div class="toolbar"><fieldset><legend>Show</legend>{boxes}</fieldset>'
        f'<nav class="envs" aria-label="environments">{"".join(nav)}</nav></div>'
        f'{"".join(sections)}</main>'
        '<footer>Generated by <code>python -m eval.site</code> from <code>leaderboard.json</code>. Lower is better '
        'for every metric except success. Click a column header to sort; the checkboxes filter by entry kind, the '
        'scenario menus filter each suite. Colours: Okabe–Ito palette, each entry also has its own dash pattern.</footer>'
        f"<script>{JS}</script></body></html>\n"
    )


def _suites(env: dict) -> list[tuple[str, dict]]:
    """The env's suites, ``paper`` first, then ``heldout``, then any other."""
    pref = {"paper": 0, "heldout": 1}
    return sorted(env.get("suites", {}).items(), key=lambda kv: (pref.get(kv[0], 2), kv[0]))


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".index.", suffix=".html.tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_site(out_dir: str | os.PathLike) -> Path:
    """Write ``<out_dir>/index.html`` from the results in ``out_dir``; returns its path.
    FileNotFoundError if ``out_dir`` has no ``leaderboard.json``."""
    out = Path(out_dir)
    src = out / "leaderboard.json"
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no leaderboard here (run `smc-eval leaderboard --out {out}` first)")
    lb = json.loads(src.read_text(encoding="utf-8"))
    traces = collect_traces(out, lb)
    page = build_page(out, lb, traces, _registered())
    dest = out / "index.html"
    _write_atomic(dest, page)
    try:
        os.chmod(dest, 0o644)
    except OSError:
        pass
    return dest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eval.site", description="Write <out>/index.html, the leaderboard as "
                                 "a static page, from an existing results folder.")
    ap.add_argument("--out", default="results/leaderboard", help="results folder of `smc-eval leaderboard` "
                    "(default: %(default)s)")
    ns = ap.parse_args(argv)
    try:
        p = write_site(ns.out)
    except (FileNotFoundError, json.JSONDecodeError) as exc:
        print(f"eval.site: error: {exc}", file=sys.stderr)
        return 2
    print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
