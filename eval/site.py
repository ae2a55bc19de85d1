"""The leaderboard as one static, self-contained web page: ``<out>/index.html``.

``write_site(out_dir)`` reads ``leaderboard.json`` of an existing results folder (written by
``smc-eval leaderboard --out DIR``), the recorded traces in ``<out>/cache/`` and, where present,
``<out>/trajectories/<task key>.npz`` (:mod:`eval.trajectories`), and writes ``index.html``:

* no server, no network: everything (tables, inline SVG plots, the CSS and ~150 lines of
  JavaScript of ``eval/site_assets/``) is inside the page, which opens from the file system (``file://``); links to the sibling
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

* per env, when ``<out>/animations/`` has one (:mod:`eval.animations`, written by
  ``smc-eval leaderboard``): a short GIF of its default scenario under the best-ranked entry of
  its paper suite, embedded as a data URI with an alt text and a caption.

``smc-eval leaderboard`` writes the page with its other files; ``smc-eval site --out DIR`` and
``python -m eval.site --out DIR`` rebuild it (embedding the animations that exist; they are not
re-rendered: ``python -m eval.animations --out DIR`` does that). The code: :mod:`eval.site_common` (formatting),
:mod:`eval.site_traces` (which recorded episodes to plot), :mod:`eval.site_tables`,
:mod:`eval.site_plots` (:mod:`eval.site_svg` draws), this module the page.

Without JavaScript the page is still complete (the tables and plots are plain HTML/SVG);
sorting and filtering need it. ``python -m eval.site --out DIR`` is the command line.

Traces are taken from cache entries only when the episode they record is the one in
``leaderboard.json`` (same env, suite and version, scenario, entry, seed, and the same
metrics): a cache left over from other code is never plotted as the current results.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from eval.site_common import (  # noqa: F401 - re-exported (eval.site is the public module)
    _SLUG,
    _T975,
    CHATTER_FACTOR,
    KINDS,
    LINE_POINTS,
    _e,
    _registered,
    base_name,
    entry_kind,
    fmt,
    fmt_plain,
    hash_str,
    href,
    mean_ci,
    num,
    slug,
    stat_ci,
    t975,
)
from eval.site_plots import (  # noqa: F401 - re-exported (eval.site is the public module)
    _chattering,
    _style,
    _thin,
    _use_log,
    scenario_plots,
)
from eval.site_tables import (  # noqa: F401 - re-exported (eval.site is the public module)
    SCEN_METRICS,
    Row,
    _cell,
    _groups,
    _score_ci,
    _seed_group_cells,
    _seeds,
    _short,
    _split_label,
    _status_cell,
    _tbody,
    _th,
    ranking_table,
    scenario_table,
)
from eval.site_traces import (  # noqa: F401 - re-exported (eval.site is the public module)
    Trace,
    _episode,
    _same_metrics,
    _trace_from_cache,
    _trace_from_npz,
    collect_traces,
)


# --------------------------------------------------------------------------------- page
def _asset(name: str) -> str:
    """A file of ``eval/site_assets/`` (package data), read once."""
    if name not in _ASSETS:
        from importlib.resources import files

        _ASSETS[name] = files("eval").joinpath("site_assets", name).read_text(encoding="utf-8")
    return _ASSETS[name]


_ASSETS: dict[str, str] = {}


def __getattr__(name: str) -> str:  # CSS and JS, as before the assets moved to files
    if name in ("CSS", "JS"):
        return "\n" + _asset("site.css" if name == "CSS" else "site.js")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    from eval.animations import read_animations

    anims = read_animations(out)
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
        if env_id in anims:
            parts.append(_animation_html(out, env, anims[env_id]))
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
        f"<title>smc-gym leaderboard</title><style>\n{_asset('site.css')}</style></head><body>"
        f'<header class="top"><div class="inner"><div><h1>smc-gym leaderboard</h1><p>{sub}</p></div>'
        + (f'<p class="files">data: {links}</p>' if links else "") + '</div></header><main>'
        f"{quick}{_protocol_html(lb, out)}{_glance(envs, registered)}"
        f'<div class="toolbar"><fieldset><legend>Show</legend>{boxes}</fieldset>'
        f'<nav class="envs" aria-label="environments">{"".join(nav)}</nav></div>'
        f'{"".join(sections)}</main>'
        '<footer>Generated by <code>python -m eval.site</code> from <code>leaderboard.json</code>. Lower is better '
        'for every metric except success. Click a column header to sort; the checkboxes filter by entry kind, the '
        'scenario menus filter each suite. Colours: Okabe–Ito palette, each entry also has its own dash pattern.</footer>'
        f"<script>\n{_asset('site.js')}</script></body></html>\n"
    )


def _animation_html(out: Path, env: dict, a: dict) -> str:
    """The env's animation (``animations/<plant>.gif``) as an ``<img>`` with a data URI (the page
    stays one file), its alt text and caption naming the env, scenario, seed and policy."""
    import base64

    data = base64.b64encode((out / "animations" / str(a["file"])).read_bytes()).decode("ascii")
    title = (env.get("title") or env.get("env_id", "")).split(" (")[0]
    entry, scen = str(a.get("entry", "")), str(a.get("scenario", ""))
    secs, fps = float(a.get("seconds", 0)), float(a.get("fps", 0))
    alt = (f"Animation of {title} ({a.get('env_id', '')}) in scenario {scen}, seed {a.get('seed', '')}, "
           f"under {entry}: {secs:.0f} s of simulated time in real time")
    fb = a.get("fallbacks") or []
    why = (f" ({len(fb)} higher-ranked entr{'y' if len(fb) == 1 else 'ies'} could not be recorded)" if fb else "")
    cap = (f'Default scenario <code>{_e(scen)}</code> (paper suite, seed {_e(a.get("seed", ""))}) under '
           f'<code>{_e(entry)}</code>, the best-ranked entry of the paper suite{_e(why)}: {secs:.0f} s of simulated '
           f'time, real time at {fps:.0f} fps · <a href="{href("animations/" + str(a["file"]))}">GIF</a>')
    return (f'<figure class="anim"><img src="data:image/gif;base64,{data}" alt="{_e(alt)}" '
            f'width="{int(a.get("width", 0)) or 480}" height="{int(a.get("height", 0)) or 300}" decoding="async">'
            f'<figcaption class="small muted">{cap}</figcaption></figure>')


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
