"""Leaderboard orchestration: entries x scenarios x seeds, a process pool, a cache, ranking.

``run_leaderboard(LeaderboardConfig(...))`` plans every episode (:class:`EpisodeTask`),
reuses finished ones from ``<out>/cache/<key>.json`` when ``resume`` is set, runs the rest in
a ``ProcessPoolExecutor`` (spawn context, one torch thread per worker) or in-process for one
worker (``backend="ray"``: as Ray tasks, :mod:`eval.ray_backend`; Ray is imported only then),
writes each finished episode to the cache atomically, then aggregates the results
SORTED BY KEY (so the numbers do not depend on the number of workers or on completion
order) and writes the reports (:mod:`eval.report`, :mod:`eval.plots`). The result files are
replaced atomically only at the very end: an interrupted run leaves the previous ones intact.

Ranking (per env and suite): the suite score is the mean over the suite's scenarios of the
per-scenario mean of the primary metric (each scenario weighs the same). Entries are
ordered by (success rate, descending; score, ascending); equal keys share a rank (a tie:
"1, 1, 3") and are marked. An entry with any episode that raised (or gave a NaN metric) is
not ranked: its row says ``failed`` with the first error message, its other numbers are over
the episodes that completed.

Confidence intervals (issue #19): every ranked row carries the 95 % confidence interval of its
score (``score_ci_lo``, ``score_ci_hi``), a stratified bootstrap (:mod:`eval.stats`, fixed seed
and 2000 resamples) over its units, stratified by scenario: the episodes of an SMC baseline or a
one-seed entry, the seed x episode units of a seed group; each (scenario, entry) cell with >= 2
episodes has the interval of its mean primary metric (``stats[primary]["ci_lo"/"ci_hi"]``).
Ranked rows whose intervals overlap with the row ranked just above them, at the same success
rate, share a ``separable_group`` and are marked ``not_separable`` (:func:`_separability`).

Seed groups: when the planner finds two or more seed entries ``<name>#k`` of one entry
(:func:`eval.planning.seed_groups`), it runs the seed entries, and ``<name>`` is ranked as one
row computed over every seed x episode unit of its seeds (per scenario: the pooled mean, i.e.
with equal episode counts the mean over seeds; score: the mean over scenarios); the ``<name>#k``
rows follow the ranked and failed rows, unranked, with ``seed_of``. With one seed (all shipped
entries today) the entry is run under ``<name>`` and nothing of the above changes.

Inputs are checked before any episode runs (:func:`validate_config`, :func:`check_out`,
:func:`probe_user_entry`): a bad argument, an ``--out`` that cannot be written or a user
checkpoint that cannot act in its env raises :class:`InvalidArgument` naming it. A run that
scored nothing (every entry failed, or every env was unavailable) raises :class:`NothingScored`
and leaves the previous result files as they were.

The cache and its checks are :mod:`eval.cache` (each completed episode also leaves its
trajectory, ``<out>/trajectories/<key>.npz``, for the web page ``index.html`` written with the
reports by :func:`eval.site.write_site`); the argument checks and the plan are
:mod:`eval.planning`. Their public names are importable from here.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eval.cache import (  # noqa: F401 - re-exported: eval.leaderboard is the public module
    _jsonable,
    _unjson,
    cache_digest,
    cache_dir,
    check_cached,
    impossible_metrics,
    load_cached,
    store,
)
from eval.episodes import EpisodeTask, metric_names, metric_units, run_episode  # noqa: F401
from eval.planning import (  # noqa: F401 - re-exported
    REPO_ROOT,
    EnvPlan,
    InvalidArgument,
    LeaderboardConfig,
    LeaderboardError,
    NothingScored,
    _git,
    _one_line,
    _probe_env,
    _select_envs,
    check_out,
    code_fingerprint,
    plan_env,
    plan_tasks,
    probe_user_entry,
    validate_config,
)
from eval.protocol import PROTOCOLS, EnvProtocol
from eval.stats import stratified_bootstrap_ci


# ------------------------------------------------------------------------------ running
def worker_init() -> None:
    """Per worker (and for the in-process run): one thread, Agg backend, quiet warnings."""
    import warnings

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    warnings.filterwarnings("ignore")
    if "torch" in sys.modules:  # else run_episode sets it once a learned policy imports torch
        sys.modules["torch"].set_num_threads(1)


def _cost(task: EpisodeTask) -> float:
    from smc_gym.scenarios import get_scenario

    p = PROTOCOLS[task.env_id]
    dur = task.duration or get_scenario(task.scenario, p.plant).duration
    rate = {"cartpole": 100.0, "usv": 100.0}.get(p.plant, 1000.0)
    return dur * rate


def _warn(msg: str) -> None:
    print(f"smc-eval: warning: {msg}", file=sys.stderr, flush=True)


def execute(
    tasks: list[EpisodeTask],
    out: str | os.PathLike,
    workers: int,
    resume: bool,
    on_result: Callable[[dict, bool], None] | None = None,
    warn: Callable[[str], None] | None = _warn,
    backend: str = "local",
    address: str | None = None,
) -> dict[str, dict]:
    """Run (or reuse) every task; returns results by key. ``on_result(res, cached)`` per episode;
    ``warn(message)`` per cache entry that exists but cannot be used (it is recomputed).

    ``backend="ray"`` runs the episodes that are not cached as Ray tasks
    (:func:`eval.ray_backend.run_tasks`, ``address`` as there; a local Ray gets ``workers``
    CPUs); results are stored by this process as they arrive, exactly as below."""
    results: dict[str, dict] = {}
    todo = []
    for t in tasks:
        res, why = check_cached(out, t) if resume else (None, "")
        if why and warn is not None:
            warn(f"cache entry {cache_dir(out) / (t.key() + '.json')} ({t.entry} {t.scenario} seed {t.seed}): "
                 f"{why}; recomputing it")
        if res is not None:
            results[t.key()] = res
            if on_result:
                on_result(res, True)
        else:
            todo.append(t)
    todo.sort(key=lambda t: (-_cost(t), t.sort_key))  # longest first: better load balance
    if backend == "ray":
        from eval import ray_backend

        def done(res: dict) -> None:
            results[res["key"]] = res
            if on_result:
                on_result(res, False)

        ray_backend.run_tasks(todo, out, store, done, workers=workers, address=address, init=worker_init)
        return results
    if workers <= 1 or len(todo) <= 1:
        worker_init()
        for t in todo:
            res = run_episode(t)
            store(out, res)
            results[res["key"]] = res
            if on_result:
                on_result(res, False)
        return results
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=worker_init) as pool:
        futs = {pool.submit(run_episode, t): t for t in todo}
        try:
            for fut in cf.as_completed(futs):
                t = futs[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - a crashed worker is that episode's failure
                    res = {"key": t.key(), "task": dataclasses.asdict(t), "status": "error",
                           "error": f"worker crashed: {type(exc).__name__}: {exc}"[:400], "metrics": {}, "trace": None}
                store(out, res)
                results[res["key"]] = res
                if on_result:
                    on_result(res, False)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return results


# --------------------------------------------------------------------------- aggregation
def _stats(vals: list[float]) -> dict:
    a = np.asarray(vals, dtype=np.float64)
    if a.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    with np.errstate(invalid="ignore"):
        std = float(np.std(a)) if np.all(np.isfinite(a)) else (0.0 if np.all(a == a[0]) else math.nan)
        return {"mean": float(np.mean(a)), "std": std, "min": float(np.min(a)), "max": float(np.max(a)), "n": int(a.size)}


def _interval(values_by_stratum: dict[str, list[float]]) -> dict:
    """``{"ci_lo", "ci_hi"}``: the 95 % stratified bootstrap confidence interval of the mean of
    means (:func:`eval.stats.stratified_bootstrap_ci`, fixed seed and resample count)."""
    ci = stratified_bootstrap_ci(values_by_stratum)
    return {"ci_lo": ci.low, "ci_hi": ci.high}


def _summary(p: EnvProtocol, eps: list[dict]) -> dict:
    """One (scenario, entry) cell: counts, first error, per-metric stats over the ok episodes
    (the primary metric with its 95 % confidence interval over them when there are >= 2)."""
    ok = [e for e in eps if e["status"] == "ok"]
    stats = {m: _stats([e["metrics"][m] for e in ok if e["metrics"].get(m) is not None]) for m in metric_names(p)}
    prim = [float(e["metrics"][p.primary]) for e in ok if e["metrics"].get(p.primary) is not None]
    if len(prim) >= 2 and not any(math.isnan(v) for v in prim):
        stats[p.primary].update(_interval({"episodes": prim}))
    errors = [e["error"] for e in eps if e["status"] != "ok"]
    return {"n_episodes": len(eps), "n_ok": len(ok), "n_errors": len(errors),
            "n_success": int(sum(e["metrics"].get("success", 0.0) for e in ok)),
            "error": errors[0] if errors else "", "stats": stats, "episodes": eps}


def aggregate(plans: list[EnvPlan], tasks: list[EpisodeTask], results: dict[str, dict]) -> dict:
    """The leaderboard as plain data (see :mod:`eval.report` for its layout)."""
    envs: dict[str, Any] = {}
    for plan in plans:
        p = plan.proto
        env_out: dict[str, Any] = {
            "env_id": p.env_id, "plant": p.plant, "title": p.title, "status": plan.status,
            "primary": p.primary, "primary_definition": p.primary_definition, "primary_unit": p.primary_unit,
            "units": metric_units(p), "metrics": metric_names(p), "entries": list(plan.entries), "suites": {},
            "traces": {},
        }
        if plan.groups:
            env_out["seed_groups"] = {b: list(v) for b, v in plan.groups.items()}
        envs[p.env_id] = env_out
        if plan.status != "ok":
            continue
        for suite, scens in plan.scenarios.items():
            s_out: dict[str, Any] = {
                "suite_version": p.suite_version(suite), "missing_scenarios": plan.missing_scenarios[suite],
                "scenarios": {}, "ranking": [],
            }
            env_out["suites"][suite] = s_out
            for s in scens:
                sc_out = {"version": plan.scenario_versions[s], "seeds": plan.seeds[(suite, s)],
                          "stochastic": plan.stochastic[s], "entries": {}}
                s_out["scenarios"][s] = sc_out
                cells: dict[str, dict] = {}
                for entry in (e for e in plan.entries if e not in plan.groups):
                    eps = []
                    for t in sorted((t for t in tasks if t.env_id == p.env_id and t.suite == suite
                                     and t.scenario == s and t.entry == entry), key=lambda t: t.seed):
                        r = results.get(t.key())
                        if r is None:
                            r = {"status": "error", "error": "not run (interrupted)", "metrics": {}}
                        eps.append({"seed": t.seed, "status": r["status"], "error": r.get("error", ""),
                                    "metrics": r.get("metrics", {})})
                        if r.get("trace") is not None:
                            env_out["traces"][entry] = {"scenario": s, "seed": t.seed, **r["trace"]}
                    cells[entry] = _summary(p, eps)
                for base, seeds in plan.groups.items():  # over every seed x episode unit of its seeds
                    cells[base] = {**_summary(p, [e for k in seeds for e in cells[k]["episodes"]]),
                                   "episodes": [], "seed_entries": list(seeds)}
                sc_out["entries"] = {e: cells[e] for e in plan.entries}
            s_out["ranking"] = rank(p, s_out, plan.entries, plan.groups)
    return envs


def _units(p: EnvProtocol, s_out: dict, entry: str, groups: dict[str, list[str]]) -> dict[str, list[float]]:
    """Per scenario, the primary metric of the ok units (episodes; seed x episode for a group)."""
    out = {}
    for s, sc in s_out["scenarios"].items():
        eps = [e for k in groups.get(entry, [entry]) for e in sc["entries"][k]["episodes"]]
        out[s] = [float(e["metrics"][p.primary]) for e in eps
                  if e["status"] == "ok" and e["metrics"].get(p.primary) is not None]
    return out


def rank(p: EnvProtocol, s_out: dict, entries: list[str], groups: dict[str, list[str]] | None = None) -> list[dict]:
    """Ranked rows (module docstring), each ranked row with its score's 95 % confidence
    interval (``score_ci_lo``, ``score_ci_hi``) and its separability group; then the unranked
    ones; then a seed group's per-seed rows (``seed_of``: the group's name; never ranked)."""
    groups = groups or {}
    seed_rows = {k: b for b, ks in groups.items() for k in ks}
    rows = []
    for entry in entries:
        per = {s: sc["entries"][entry] for s, sc in s_out["scenarios"].items()}
        n_ep = sum(v["n_episodes"] for v in per.values())
        n_err = sum(v["n_errors"] for v in per.values())
        n_succ = sum(v["n_success"] for v in per.values())
        means = [v["stats"][p.primary]["mean"] for v in per.values()]
        score = float(np.mean(means)) if means and all(m is not None for m in means) else None
        err = next((v["error"] for v in per.values() if v["error"]), "")
        rows.append({"entry": entry, "score": score, "n_episodes": n_ep, "n_errors": n_err, "n_success": n_succ,
                     "success_rate": (n_succ / n_ep) if n_ep else 0.0, "error": err,
                     "per_scenario": {s: v["stats"][p.primary]["mean"] for s, v in per.items()}})
    ok = [r for r in rows if r["n_errors"] == 0 and r["score"] is not None and not math.isnan(r["score"])]
    bad = [r for r in rows if r not in ok]
    for r in ok:
        u = _units(p, s_out, r["entry"], groups)
        ci = _interval(u) if all(u.values()) else {"ci_lo": None, "ci_hi": None}
        r["score_ci_lo"], r["score_ci_hi"] = ci["ci_lo"], ci["ci_hi"]
    seeds = sorted((r for r in ok + bad if r["entry"] in seed_rows), key=lambda r: r["entry"])
    ok = [r for r in ok if r["entry"] not in seed_rows]
    bad = [r for r in bad if r["entry"] not in seed_rows]
    ok.sort(key=lambda r: (-r["success_rate"], r["score"], r["entry"]))
    prev, prev_rank = None, 0
    for i, r in enumerate(ok):
        k = (r["success_rate"], r["score"])
        r["rank"] = prev_rank if k == prev else i + 1
        prev, prev_rank = k, r["rank"]
    _separability(ok)
    for r in ok + seeds:
        r["tie"] = r in ok and sum(1 for q in ok if q["rank"] == r["rank"]) > 1
        if r["error"] == "" and r["n_errors"] == 0 and r["n_success"] < r["n_episodes"]:
            r["status"] = f"unsuccessful in {r['n_episodes'] - r['n_success']}/{r['n_episodes']} episodes (terminated or diverged)"
        elif r["n_errors"] == 0 and r["score"] is not None:
            r["status"] = "ok"
    bad.sort(key=lambda r: r["entry"])
    for r in bad + [r for r in seeds if "status" not in r]:
        r["rank"] = None
        r["tie"] = False
        r["status"] = f"failed ({r['n_errors']}/{r['n_episodes']} episodes): {r['error'] or 'no score'}"
    for r in seeds:
        r["rank"], r["tie"], r["seed_of"] = None, False, seed_rows[r["entry"]]
    return ok + bad + seeds


def _separability(ok: list[dict]) -> None:
    """``separable_group`` (1, 2, ... down the ranking) and ``not_separable`` on ranked rows:
    a row joins the group of the row ranked just above it when both have the same success rate
    and their score confidence intervals overlap (closed intervals; a row without an interval
    overlaps nothing); ``not_separable`` is true for the rows of a group of two or more."""
    group = 0
    for i, r in enumerate(ok):
        q = ok[i - 1] if i else None
        joined = (q is not None and q["success_rate"] == r["success_rate"]
                  and None not in (q["score_ci_lo"], q["score_ci_hi"], r["score_ci_lo"], r["score_ci_hi"])
                  and r["score_ci_lo"] <= q["score_ci_hi"] and q["score_ci_lo"] <= r["score_ci_hi"])
        group += 0 if joined else 1
        r["separable_group"] = group
    for r in ok:
        r["not_separable"] = sum(1 for q in ok if q["separable_group"] == r["separable_group"]) > 1


# ------------------------------------------------------------------------------- driver
@dataclass
class LeaderboardResult:
    header: dict
    envs: dict
    out: Path
    n_tasks: int
    n_cached: int
    wall_s: float
    warnings: list[str] = field(default_factory=list)


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


def run_leaderboard(cfg: LeaderboardConfig, progress: bool = True) -> LeaderboardResult:
    """Plan, run (or resume), aggregate and write the leaderboard; see the module docstring."""
    import datetime

    import smc_gym  # noqa: F401 - registers ids
    from eval import report, site

    t0 = time.perf_counter()
    protos, users = validate_config(cfg)  # every argument, before anything is written or run
    out = check_out(cfg.out, plots=cfg.plots)
    fp = code_fingerprint()
    plans = [plan_env(p, cfg, users) for p in protos]
    by_env = {pl.proto.env_id: pl for pl in plans}
    for ue in users:  # a user entry that cannot act is refused before any entry runs
        probe_user_entry(ue, by_env[ue.spec.env_id])
    tasks = plan_tasks(plans, fp)
    if not tasks:
        why = "; ".join(f"{pl.proto.env_id}: {pl.status}" for pl in plans if pl.status != "ok")
        raise NothingScored(f"nothing to run ({why or 'no episodes'}); the results in {out} were left as they were")
    workers = cfg.workers or default_workers()
    n_cached = 0
    warnings: list[str] = []

    def warn(msg: str) -> None:
        warnings.append(msg)
        _warn(msg)

    bar = None
    if progress:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        bar = Progress(TextColumn("[bold]leaderboard"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                       TextColumn("{task.description}"), transient=False)
    try:
        if bar is not None:
            bar.start()
            tid = bar.add_task("", total=len(tasks))

        def on_result(res: dict, cached: bool) -> None:
            nonlocal n_cached
            n_cached += int(cached)
            if bar is not None:
                t = res["task"]
                bar.update(tid, advance=1, description=f"{t['entry']} {t['scenario']} {t['seed']}")

        results = execute(tasks, out, workers, cfg.resume, on_result, warn, backend=cfg.backend, address=cfg.address)
    finally:
        if bar is not None:
            bar.stop()
    envs = aggregate(plans, tasks, results)
    ranked = [r for e in envs.values() if e["status"] == "ok" for s in e["suites"].values() for r in s["ranking"]]
    if not any(r["rank"] is not None for r in ranked):
        first = next((r["error"] for r in ranked if r["error"]), "no score")
        raise NothingScored(f"nothing was scored: every entry failed ({len(tasks)} episodes; first error: "
                            f"{_one_line(first)[:200]}); the results in {out} were left as they were")
    wall = time.perf_counter() - t0
    header = {
        "package_version": fp["version"],
        "commit": fp["commit"],
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "wall_time_s": None,  # filled by the report writer
        "suite": cfg.suite,
        "quick": cfg.quick,
        "episodes_arg": cfg.episodes,
        "n_episodes": len(tasks),
        "n_cached": n_cached,
    }
    t_reports = time.perf_counter()
    anim_errors: list[BaseException] = []
    anim_wall = [0.0]

    def animate() -> None:  # the page's animations, in --workers - 1 processes, while the reports are written
        try:
            from eval import animations

            animations.write_animations(out, quick=cfg.quick, warn=warn, envs=envs,
                                        processes=max(1, workers - 1), code=fp)
            anim_wall[0] = time.perf_counter() - t_reports
        except Exception as exc:  # noqa: BLE001 - never a reason to fail the run
            anim_errors.append(exc)

    import threading

    anim = threading.Thread(target=animate, name="smc-eval-animations", daemon=True)
    anim.start()
    try:
        report.write_all(out, header, envs, plots=cfg.plots, wall_start=t0)
        t_anim = time.perf_counter()
    finally:
        anim.join()
    for exc in anim_errors:
        warn(f"animations not written: {type(exc).__name__}: {exc}")
    t_site = time.perf_counter()
    site.write_site(out)  # index.html, from the files just written and the episodes' trajectories
    t_end = time.perf_counter()
    # informational, md only (never in the csv or json): where the wall time went
    # animations_s: the time the animations added after the reports (they overlap with them)
    timing = {"episodes_s": t_reports - t0, "reports_s": t_anim - t_reports, "animations_s": t_site - t_anim,
              "page_s": t_end - t_site, "animations_render_s": anim_wall[0]}
    report.atomic.write_text(out / "leaderboard.md", report.md_text(
        {**header, "wall_time_s": round(t_end - t0, 1), "timing": timing}, envs))
    header["wall_time_s"] = round(time.perf_counter() - t0, 1)
    header["timing"] = {k: round(v, 2) for k, v in timing.items()}
    return LeaderboardResult(header, envs, out, len(tasks), n_cached, wall, warnings)
