"""The recorded episodes the page plots (:mod:`eval.site`): cache traces and trajectory files, kept only when they match leaderboard.json."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eval.site_common import (
    num,
)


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
