"""Leaderboard writers: ``leaderboard.md``, ``leaderboard.csv``, ``leaderboard.json`` (atomic).

* ``leaderboard.csv``: long format, one row per (env, suite, scenario, entry, metric) with
  mean, std, min, max over the episodes, plus one ``score`` row per (env, suite, entry) with
  scenario ``*`` carrying the rank. No date, wall time or machine facts: two runs of the same
  command on the same code give byte-identical files.
* ``leaderboard.md``: the protocol header (seeds, episodes, how many of them came from the
  cache, suite and scenario versions, package version, git commit, date, wall time), then
  per env and suite the ranking table and per scenario the metrics tables.
* ``leaderboard.json``: the header and everything aggregated, with every episode's metrics.

An entry with several training seeds (a seed group, :mod:`eval.leaderboard`) has its grouped row
``<name>`` (ranked) and its per-seed rows ``<name>#k`` (unranked, status from their own episodes)
in all three files; the csv keeps its columns (the confidence intervals are in the md and json
only, so the csv of entries without seed groups is byte-identical to before).

Floats are written with 10 significant digits in csv/json (``inf`` as the string "inf"),
4 in the md tables. Entries are always named by their registry name (or ``--policy`` NAME).
"""

from __future__ import annotations

import csv
import io
import math
import time
from pathlib import Path
from typing import Any

from eval.protocol import HELDOUT_SEED_BASE, PAPER_SEED_BASE, TRAINING_SEED_RANGE
from eval.stats import LEVEL, N_RESAMPLES, SEED
from smc_gym import atomic

CSV_FIELDS = (
    "env_id", "suite", "suite_version", "scenario", "scenario_version", "entry", "rank", "tie", "status",
    "n_episodes", "n_ok", "n_success", "metric", "unit", "mean", "std", "min", "max", "seeds",
    "package_version", "commit",
)
# the only header fields that differ between runs with equal numbers (a resumed run reuses
# n_cached episodes from the cache; the csv never shows them)
VOLATILE = ("date", "wall_time_s", "n_cached")


def fnum(x: Any, digits: int = 10) -> str:
    if x is None:
        return ""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, f".{digits}g")


def _md(x: Any) -> str:
    return fnum(x, 4) if x is not None else "-"


def _pm(st: dict, spread: bool = False) -> str:
    if not st or st.get("mean") is None:
        return "-"
    if st["n"] <= 1:
        return _md(st["mean"])
    s = f"{_md(st['mean'])} ± {_md(st['std'])}"
    if spread:
        s += f" [{_md(st['min'])}, {_md(st['max'])}]"
    return s


def short_names(names: list[str]) -> list[str]:
    """Scenario names without their common ``<plant>_..._`` prefix (for narrow tables)."""
    if len(names) < 2:
        return [n.split("_", 1)[-1] for n in names]
    parts = [n.split("_") for n in names]
    k = 0
    while all(len(p) > k + 1 for p in parts) and len({p[k] for p in parts}) == 1:
        k += 1
    return ["_".join(p[k:]) for p in parts]


def _esc(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _seeds_str(seeds: list[int]) -> str:
    if len(seeds) <= 3:
        return ", ".join(map(str, seeds))
    return f"{seeds[0]}..{seeds[-1]} ({len(seeds)})"


# ------------------------------------------------------------------------------------ csv
def csv_text(header: dict, envs: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    pv, commit = header["package_version"], header["commit"]
    for env_id in sorted(envs):
        e = envs[env_id]
        if e["status"] != "ok":
            w.writerow([env_id, "", "", "", "", "", "", "", e["status"], 0, 0, 0, "", "", "", "", "", "", "", pv, commit])
            continue
        for suite in sorted(e["suites"]):
            s = e["suites"][suite]
            sv = s["suite_version"]
            for r in s["ranking"]:
                w.writerow([env_id, suite, sv, "*", "", r["entry"], "" if r["rank"] is None else r["rank"],
                            int(r["tie"]), r["status"], r["n_episodes"], r["n_episodes"] - r["n_errors"],
                            r["n_success"], "score", e["primary_unit"], fnum(r["score"]), "", "", "", "",
                            pv, commit])
            ranks = {r["entry"]: r for r in s["ranking"]}
            for scen in sorted(s["scenarios"]):
                sc = s["scenarios"][scen]
                seeds = " ".join(map(str, sc["seeds"]))
                for entry in sorted(sc["entries"]):
                    v = sc["entries"][entry]
                    status = "ok" if not v["error"] else f"error: {v['error']}"
                    rk = ranks[entry]["rank"]
                    for m in e["metrics"]:
                        st = v["stats"][m]
                        w.writerow([env_id, suite, sv, scen, sc["version"], entry, "" if rk is None else rk,
                                    int(ranks[entry]["tie"]), status, v["n_episodes"], v["n_ok"], v["n_success"], m,
                                    e["units"].get(m, ""), fnum(st["mean"]), fnum(st["std"]), fnum(st["min"]),
                                    fnum(st["max"]), seeds, pv, commit])
    return buf.getvalue()


# ----------------------------------------------------------------------------------- json
def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else fnum(obj)
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def json_obj(header: dict, envs: dict) -> dict:
    body = {k: {kk: vv for kk, vv in v.items() if kk != "traces"} for k, v in envs.items()}
    return _clean({"protocol": protocol_facts(header), "envs": body})


def protocol_facts(header: dict) -> dict:
    return {
        **header,
        "seeds": {
            "paper": f"{PAPER_SEED_BASE} + i",
            "heldout": f"{HELDOUT_SEED_BASE} + i",
            "training_seed_range": [TRAINING_SEED_RANGE.start, TRAINING_SEED_RANGE.stop - 1],
        },
        "ranking": "per env and suite: score = mean over scenarios of the per-scenario mean primary metric; "
                   "order by success rate (desc) then score (asc); equal keys tie; entries with errors not ranked",
        "confidence_interval": {
            "level": LEVEL, "method": "percentile bootstrap (inverted empirical CDF), stratified by scenario "
            "(Agarwal et al. 2021, rliable); units: episodes, or seed x episode for a seed group",
            "statistic": "score: mean over scenarios of the per-scenario mean; per scenario: the mean",
            "n_resamples": N_RESAMPLES, "rng_seed": SEED,
            "not_separable": "a ranked row whose score confidence interval overlaps that of the row ranked just above "
                             "it, at the same success rate, joins its separable_group",
        },
        "seed_entries": "'<name>#k' is training seed k of a learned entry ('<name>' = seed 0); with >= 2 seeds "
                        "'<name>' is ranked over all seed x episode units and the '#k' rows are listed unranked",
    }


# ------------------------------------------------------------------------------------- md
def md_text(header: dict, envs: dict) -> str:
    h = header
    L = ["# smc-gym leaderboard", ""]
    L += ["| protocol | value |", "| --- | --- |"]
    eps = "protocol defaults (below)" if h.get("episodes_arg") is None else str(h["episodes_arg"])
    rows = [
        ("package version (smc_gym.__version__)", h["package_version"]),
        ("git commit", h["commit"]),
        ("suite", h["suite"]),
        ("episodes per stochastic scenario", eps + (" (quick: 1, shortened horizons)" if h.get("quick") else "")),
        ("paper seeds", f"{PAPER_SEED_BASE} + i"),
        ("held-out seeds", f"{HELDOUT_SEED_BASE} + i (training uses {TRAINING_SEED_RANGE.start}-{TRAINING_SEED_RANGE.stop - 1})"),
        ("episodes run", h["n_episodes"]),
        ("episodes from the cache (--resume)", h.get("n_cached", 0)),
        ("date", h["date"]),
        ("wall time (s)", "" if h.get("wall_time_s") is None else f"{h['wall_time_s']:.1f}"),
    ]
    tm = h.get("timing")
    if tm:  # informational, on the wall-time row (md only: the csv and the json never carry it)
        a, b = rows[-1]
        rows[-1] = (a, f"{b} (episodes {tm['episodes_s']:.1f} · reports and plots {tm['reports_s']:.1f} · "
                       f"animations +{tm['animations_s']:.1f} (rendered in {tm.get('animations_render_s', 0.0):.1f}, "
                       f"alongside the reports) · page {tm['page_s']:.1f})")
    L += [f"| {a} | {_esc(b)} |" for a, b in rows]
    L += ["", "Deterministic scenarios (nothing random, no sensor noise) are run once, on the first seed; "
          "stochastic ones on the first N seeds of the suite's list. Ranking per env and suite: score = mean over "
          "the suite's scenarios of each scenario's mean primary metric (lower is better); order by success rate, "
          "then score; equal keys share a rank (marked `=`); an entry with an episode that raised or gave NaN is "
          "not ranked and shows its error. `mean ± std` over episodes; `[min, max]` for the primary metric.", "",
          f"Confidence interval: the {LEVEL:.0%} confidence interval of the score, a percentile bootstrap over the "
          "entry's episodes (seed x episode for an entry with several training seeds), resampled within each "
          f"scenario ({N_RESAMPLES} resamples, random seed {SEED}: the same interval on every run); a scenario run "
          "once contributes no spread. An entry whose confidence interval overlaps that of the entry ranked just above "
          "it, at the same success rate, is *not separable* from it: the column names the group of such entries. "
          "Rows `<name>#k` are the training seeds of `<name>` (unranked; `<name>` is ranked over all of them).", ""]
    for env_id in envs:
        e = envs[env_id]
        L += [f"## {e['title']} (`{env_id}`)", ""]
        if e["status"] != "ok":
            L += [f"Not evaluated: {_esc(e['status'])}", ""]
            continue
        L += [f"Primary metric `{e['primary']}`: {e['primary_definition']}. Lower is better.", ""]
        units = e["units"]
        for suite, s in e["suites"].items():
            scen_names = list(s["scenarios"])
            L += [f"### Suite `{suite}` (version `{s['suite_version']}`)", ""]
            for scen in scen_names:
                sc = s["scenarios"][scen]
                kind = "stochastic" if sc["stochastic"] else "deterministic"
                L.append(f"- `{scen}` v{sc['version']}: {kind}, seeds {_seeds_str(sc['seeds'])}")
            if s["missing_scenarios"]:
                L.append(f"- not yet available: {', '.join(s['missing_scenarios'])}")
            L.append("")
            hdr = (["rank", "entry", f"score ({e['primary_unit']})", "95 % confidence interval", "separability"]
                   + [f"`{n}`" for n in scen_names] + ["success", "status"])
            L += ["| " + " | ".join(hdr) + " |", "|" + " --- |" * len(hdr)]
            for r in s["ranking"]:
                rk = "-" if r["rank"] is None else (f"{r['rank']}=" if r["tie"] else str(r["rank"]))
                rk = "seed" if r.get("seed_of") else rk
                cells = [rk, f"`{r['entry']}`", _md(r["score"]), _interval_md(r), _separable_md(r)]
                cells += [_md(r["per_scenario"].get(n)) for n in scen_names]
                cells += [f"{r['n_success']}/{r['n_episodes']}", _esc(r["status"])]
                L.append("| " + " | ".join(cells) + " |")
            L.append("")
            generic = [m for m in e["metrics"] if not _is_paper(m, e)]
            paper = [m for m in e["metrics"] if _is_paper(m, e)]
            for scen in scen_names:
                sc = s["scenarios"][scen]
                L += [f"#### `{scen}` ({suite})", ""]
                for cols in (generic, paper):
                    if not cols:
                        continue
                    hdr = ["entry", "n"] + [f"{m} ({units.get(m, '')})" for m in cols]
                    L += ["| " + " | ".join(hdr) + " |", "|" + " --- |" * len(hdr)]
                    for entry, v in sc["entries"].items():
                        cells = [f"`{entry}`", f"{v['n_ok']}/{v['n_episodes']}"]
                        cells += [_pm(v["stats"][m], spread=(m == e["primary"])) for m in cols]
                        L.append("| " + " | ".join(cells) + " |")
                    L.append("")
                errs = [(entry, v["error"]) for entry, v in sc["entries"].items() if v["error"]]
                for entry, msg in errs:
                    L.append(f"- `{entry}` failed: {_esc(msg)}")
                if errs:
                    L.append("")
    return "\n".join(L).rstrip() + "\n"


def _interval_md(r: dict) -> str:
    lo, hi = r.get("score_ci_lo"), r.get("score_ci_hi")
    return "-" if lo is None or hi is None else f"[{_md(lo)}, {_md(hi)}]"


def _separable_md(r: dict) -> str:
    if r.get("separable_group") is None:
        return "-"
    return f"not separable (group {r['separable_group']})" if r.get("not_separable") else "separable"


def _is_paper(m: str, e: dict) -> bool:
    from eval.episodes import PAPER_METRICS

    return m in {n for n, _, _ in PAPER_METRICS.get(e["plant"], ())}


# -------------------------------------------------------------------------------- writing
def write_all(out: str | Path, header: dict, envs: dict, plots: bool = True, wall_start: float | None = None) -> None:
    """Write plots, csv, json, md (md last, with the wall time including everything before it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if plots:
        from eval import plots as P

        P.write_plots(out, envs)
    atomic.write_text(out / "leaderboard.csv", csv_text(header, envs))
    if wall_start is not None:
        header["wall_time_s"] = round(time.perf_counter() - wall_start, 1)
    atomic.write_json(out / "leaderboard.json", json_obj(header, envs))
    atomic.write_text(out / "leaderboard.md", md_text(header, envs))
