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

Inputs are checked before any episode runs (:func:`validate_config`, :func:`check_out`,
:func:`probe_user_entry`): a bad argument, an ``--out`` that cannot be written or a user
checkpoint that cannot act in its env raises :class:`InvalidArgument` naming it. A run that
scored nothing (every entry failed, or every env was unavailable) raises :class:`NothingScored`
and leaves the previous result files as they were.

Cache files carry ``digest`` = sha256 over a canonical JSON of their content and the task key
(:func:`cache_digest`; a guard against corruption and casual edits, not a signature). On
``--resume`` an entry that cannot be read, fails its digest, has no digest (older caches), or
holds impossible metrics (:func:`impossible_metrics`) is recomputed with a warning naming the
file.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import json
import math
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eval.episodes import (
    GENERIC_METRICS,
    PAPER_METRICS,
    EpisodeTask,
    make_entry_policy,
    make_env,
    metric_units,
    run_episode,
)
from eval.protocol import MAX_EPISODES, PROTOCOLS, SUITES, EnvProtocol, suite_seeds
from smc_gym import atomic

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class LeaderboardConfig:
    envs: list[str] | None = None  # env ids (or plant names); None: every importable env
    episodes: int | None = None  # seeds per stochastic scenario; None: the protocol's default
    suite: str = "all"  # "paper", "heldout" or "all"
    policies: list[str] = field(default_factory=list)  # NAME=PATH[:ENV_ID]
    out: str = "results/leaderboard"
    quick: bool = False
    workers: int | None = None
    resume: bool = False
    plots: bool = True
    backend: str = "local"  # "local" (a process pool) or "ray" (eval.ray_backend)
    address: str | None = None  # Ray cluster address (backend "ray"); None: RAY_ADDRESS or a local Ray


class LeaderboardError(Exception):
    """A run refused or abandoned with a one-line reason; ``exit_code`` for the CLI."""

    exit_code = 1


class InvalidArgument(LeaderboardError, ValueError):
    """An argument (or a user entry, or ``--out``) that cannot work; found before any episode."""

    exit_code = 2


class NothingScored(LeaderboardError, RuntimeError):
    """The run scored no entry: the previous result files are left as they were."""

    exit_code = 1


def _one_line(exc: BaseException | str) -> str:
    return " ".join(str(exc).split())


# ----------------------------------------------------------------------- code identity
def _git(*args: str) -> str | None:
    try:
        r = subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.decode("utf-8", "replace") if r.returncode == 0 else None


def code_fingerprint() -> dict:
    """Package version, git commit ("unknown" outside git) and a hash of uncommitted changes
    to tracked files (so a cache never serves results of different code as current).

    ``SMC_EVAL_COMMIT`` in the environment replaces both (the tests pin it, because other
    people commit to the same checkout while they run)."""
    import smc_gym

    pinned = os.environ.get("SMC_EVAL_COMMIT")  # pins the code identity (tests in a live checkout)
    head = pinned or _git("rev-parse", "HEAD")
    commit = head.strip() if head else "unknown"
    diff = _git("diff", "HEAD", "--", "smc_gym", "agents", "eval") if head and not pinned else None
    dirty = hashlib.sha256(diff.encode()).hexdigest()[:16] if diff else ""
    return {"version": smc_gym.__version__, "commit": commit, "tree": dirty}


# ------------------------------------------------------------------------------ planning
@dataclass
class EnvPlan:
    proto: EnvProtocol
    status: str  # "ok" or the error that made the env unavailable
    entries: list[str]
    entry_sources: dict[str, dict]
    scenarios: dict[str, list[str]]  # suite -> scenario names (that exist)
    missing_scenarios: dict[str, list[str]]
    scenario_versions: dict[str, str]
    seeds: dict[tuple[str, str], list[int]]  # (suite, scenario) -> seeds
    duration: float | None
    stochastic: dict[str, bool]


def _select_envs(envs: list[str] | None) -> list[EnvProtocol]:
    if not envs:
        return list(PROTOCOLS.values())
    out: list[EnvProtocol] = []
    by_plant = {p.plant: p for p in PROTOCOLS.values()}
    for e in envs:
        if e in PROTOCOLS:
            p = PROTOCOLS[e]
        elif e in by_plant:
            p = by_plant[e]
        else:
            raise InvalidArgument(f"--envs: unknown env {e!r}; valid: env ids {list(PROTOCOLS)} or plants {list(by_plant)}")
        if p not in out:  # "cartpole smc_gym/CartPole-v0" is one env
            out.append(p)
    return out


def _check_count(flag: str, v: Any, hi: int | None = None) -> None:
    ok = not isinstance(v, bool) and isinstance(v, int) and v >= 1 and (hi is None or v <= hi)
    if not ok:
        rng = f"in [1, {hi}]" if hi is not None else ">= 1"
        raise InvalidArgument(f"{flag} must be an integer {rng}, got {v!r}")


def validate_config(cfg: LeaderboardConfig) -> tuple[list[EnvProtocol], list]:
    """Check every argument without running anything: the selected protocols and the resolved
    user entries, or :class:`InvalidArgument` naming the argument."""
    from eval.checkpoints import parse_policy_arg, resolve_user_entry

    if cfg.suite not in ("paper", "heldout", "all"):
        raise InvalidArgument(f"--suite must be 'paper', 'heldout' or 'all', got {cfg.suite!r}")
    if cfg.episodes is not None:
        _check_count("--episodes", cfg.episodes, MAX_EPISODES)
    if cfg.workers is not None:
        _check_count("--workers", cfg.workers)
    if cfg.backend not in ("local", "ray"):
        raise InvalidArgument(f"--backend must be 'local' or 'ray', got {cfg.backend!r}")
    if cfg.address and cfg.backend != "ray":
        raise InvalidArgument("--address needs --backend ray")
    if cfg.backend == "ray":
        from eval.ray_backend import ray_installed  # checks without importing Ray

        if not ray_installed():
            raise InvalidArgument("--backend ray needs Ray: pip install -c constraints.txt '.[ray]'")
    protos = _select_envs(cfg.envs)
    evaluated = {p.env_id: p for p in protos}
    registered: set[str] = set()
    try:
        import agents

        for p in protos:
            registered.update(agents.list_policies(p.plant))
    except Exception:  # noqa: BLE001 - an env whose agents do not import is reported by plan_env
        pass
    names: list[str] = []
    for arg in cfg.policies:  # the names first: cheap, and independent of the files
        try:
            name = parse_policy_arg(arg)[0]
        except ValueError as exc:
            raise InvalidArgument(_one_line(exc)) from exc
        if name in names:
            raise InvalidArgument(f"--policy {name}: the name is given twice; give each --policy its own NAME")
        if name in registered:
            raise InvalidArgument(f"--policy {name}: the name is already a registered policy; choose another NAME")
        names.append(name)
    users = []
    for name, arg in zip(names, cfg.policies):
        try:
            ue = resolve_user_entry(arg)
        except Exception as exc:  # noqa: BLE001 - any problem of the argument is reported as such
            msg = _one_line(exc)
            raise InvalidArgument(msg if msg.startswith(f"--policy {name}") else f"--policy {name}: {msg}") from exc
        if ue.spec.env_id not in evaluated:
            raise InvalidArgument(f"--policy {name}: its env {ue.spec.env_id} is not among the evaluated envs "
                                  f"(--envs {' '.join(cfg.envs or [])})")
        users.append(ue)
    return protos, users


def check_out(out: str | os.PathLike, plots: bool = True) -> Path:
    """Create ``out`` (and its cache/plots folders) and write and delete a probe file in each,
    so that an ``--out`` that cannot be written is refused before any episode runs."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidArgument(f"--out {out}: exists and is not a folder")
    for d in [out, cache_dir(out)] + ([out / "plots"] if plots else []):
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".smc-eval-probe-", suffix=".tmp", dir=d)
            try:
                os.write(fd, b"probe\n")
            finally:
                os.close(fd)
                os.unlink(probe)
        except OSError as exc:
            why = exc.strerror or type(exc).__name__
            raise InvalidArgument(f"--out {out}: cannot write to {d} ({why})") from exc
    return out


def _probe_env(proto: EnvProtocol, scenario: str) -> tuple[bool, str]:
    """(stochastic?, error) for a scenario: builds the env once (cheap) to read noise_dim."""
    import gymnasium as gym

    from smc_gym.scenarios import get_scenario

    sc = get_scenario(scenario, proto.plant)
    env = gym.make(proto.env_id, scenario=scenario, disable_env_checker=True)
    try:
        noisy = int(getattr(env.unwrapped, "noise_dim", 0) or 0) > 0
    finally:
        env.close()
    return bool(sc.random or noisy), ""


def plan_env(proto: EnvProtocol, cfg: LeaderboardConfig, user_entries: list) -> EnvPlan:
    suites = SUITES if cfg.suite == "all" else (cfg.suite,)
    plan = EnvPlan(proto, "ok", [], {}, {}, {}, {}, {}, proto.quick_duration if cfg.quick else None, {})
    try:
        import agents
        from smc_gym.scenarios import get_scenario, list_scenarios

        known = set(list_scenarios(proto.plant))
        for suite in suites:
            have = [s for s in proto.scenarios(suite) if s in known]
            plan.scenarios[suite] = have
            plan.missing_scenarios[suite] = [s for s in proto.scenarios(suite) if s not in known]
            for s in have:
                plan.scenario_versions[s] = str(get_scenario(s, proto.plant).version)
                plan.stochastic[s], _ = _probe_env(proto, s)
                if cfg.episodes is not None:
                    n = cfg.episodes
                elif cfg.quick:
                    n = 1
                else:
                    n = proto.default_episodes(suite)
                plan.seeds[(suite, s)] = suite_seeds(proto.env_id, suite, n if plan.stochastic[s] else 1)
        if not any(plan.scenarios.values()):
            raise RuntimeError(f"none of the protocol's scenarios exist yet ({list(proto.paper + proto.heldout)})")
        for name in agents.list_policies(proto.plant):
            plan.entries.append(name)
            plan.entry_sources[name] = {"kind": "registry"}
        for ue in user_entries:  # names checked by validate_config (no clash, no repeat)
            if ue.spec.env_id == proto.env_id:
                plan.entries.append(ue.name)
                plan.entry_sources[ue.name] = ue.source()
    except Exception as exc:  # noqa: BLE001 - an env that is not importable is reported, not fatal
        plan.status = f"unavailable: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
    return plan


def probe_user_entry(ue, plan: EnvPlan) -> None:
    """Build a user entry's env and policy once (as :func:`eval.episodes.run_episode` does) and
    act once on a reset observation; :class:`InvalidArgument` naming the entry if it cannot."""
    p = plan.proto
    where = f"--policy {ue.name}: cannot be scored on {p.env_id}"
    if plan.status != "ok":
        raise InvalidArgument(f"{where}: the env is {plan.status}")
    suite = next(s for s in plan.scenarios if plan.scenarios[s])
    scen = plan.scenarios[suite][0]
    seed = plan.seeds[(suite, scen)][0]
    task = EpisodeTask(env_id=p.env_id, suite=suite, suite_version=p.suite_version(suite), scenario=scen,
                       scenario_version=plan.scenario_versions[scen], entry=ue.name, seed=seed,
                       duration=plan.duration, source=plan.entry_sources[ue.name])
    env = None
    try:
        env = make_env(task)
        policy = make_entry_policy(task, env)
        obs, _ = env.reset(seed=seed)
        if hasattr(policy, "reset"):
            policy.reset()
        a = np.asarray(policy.act(obs), dtype=np.float64)
        shape = env.action_space.shape
        if a.size != int(np.prod(shape)):
            raise ValueError(f"its action has shape {a.shape}, the env's action space {shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"its first action is not finite: {a.tolist()}")
    except Exception as exc:  # noqa: BLE001 - any failure refuses the entry, before the others run
        raise InvalidArgument(f"{where}: {_one_line(f'{type(exc).__name__}: {exc}')[:400]}") from exc
    finally:
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001
                pass


def plan_tasks(plans: list[EnvPlan], fingerprint: dict) -> list[EpisodeTask]:
    tasks = []
    for plan in plans:
        if plan.status != "ok":
            continue
        p = plan.proto
        for suite, scens in plan.scenarios.items():
            for s in scens:
                for entry in plan.entries:
                    for j, seed in enumerate(plan.seeds[(suite, s)]):
                        tasks.append(EpisodeTask(
                            env_id=p.env_id, suite=suite, suite_version=p.suite_version(suite), scenario=s,
                            scenario_version=plan.scenario_versions[s], entry=entry, seed=seed,
                            duration=plan.duration, source=plan.entry_sources[entry], fingerprint=fingerprint,
                            record=(suite == "paper" and s == p.plot_scenario and j == 0),
                        ))
    return sorted(tasks, key=lambda t: t.sort_key)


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


def cache_dir(out: str | os.PathLike) -> Path:
    return Path(out) / "cache"


def cache_digest(key: str, content: dict) -> str:
    """sha256 over a canonical JSON of a cache entry's content (as stored, without its
    ``digest``) and the task key it is stored under. Detects corruption and casual edits; it
    is not a signature (anyone can recompute it)."""
    blob = json.dumps({"key": key, "content": content}, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


# every metric is a magnitude, a time or a 0/1 flag: never negative, never NaN; only these
# times are inf by definition (the response never settles / never reaches 90 %)
_MAY_BE_INF = ("settling_time", "t90_", "t_set_")
_NEVER_EMPTY = tuple(m for m in GENERIC_METRICS if m not in ("rms_ss", "overshoot"))


def impossible_metrics(proto: EnvProtocol, metrics: dict) -> str:
    """Why a metrics dict cannot come from :func:`eval.episodes.run_episode` ('' if it can)."""
    allowed = set(metric_names(proto))
    missing = sorted(set(GENERIC_METRICS) - set(metrics))
    if missing:
        return f"missing metrics {missing}"
    unknown = sorted(set(metrics) - allowed, key=str)
    if unknown:
        return f"unknown metrics {unknown}"
    for k in sorted(metrics):
        v = metrics[k]
        if v is None:
            if k in _NEVER_EMPTY:
                return f"{k} is empty"
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"{k} is not a number ({v!r})"
        if math.isnan(v):
            return f"{k} is NaN"
        if math.isinf(v) and not (v > 0 and k.startswith(_MAY_BE_INF)):
            return f"{k} = {v} (must be finite)"
        if v < 0:
            return f"{k} = {v} is negative"
        if k == "success" and v not in (0.0, 1.0):
            return f"success = {v} (must be 0 or 1)"
    return ""


def check_cached(out: str | os.PathLike, task: EpisodeTask) -> tuple[dict | None, str]:
    """(the cached result, '') if ``task``'s cache entry is usable; (None, why) if it is not
    ('' when there is simply none, or it recorded an error: errors are recomputed silently,
    they may have been transient)."""
    key = task.key()
    f = cache_dir(out) / f"{key}.json"
    try:
        raw = f.read_bytes()
    except FileNotFoundError:
        return None, ""
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or type(exc).__name__})"
    try:
        d = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "not UTF-8 text (binary or corrupted)"
    except json.JSONDecodeError as exc:
        return None, f"not valid JSON ({exc.msg} at line {exc.lineno})"
    except (ValueError, RecursionError) as exc:
        return None, f"not valid JSON ({type(exc).__name__})"
    if not isinstance(d, dict):
        return None, f"a JSON {type(d).__name__}, not an object"
    if "digest" not in d:
        return None, "no digest (written before cache entries carried one)"
    digest = d.pop("digest")
    try:
        expected = cache_digest(key, d)
    except (TypeError, ValueError) as exc:
        return None, f"content cannot be hashed ({type(exc).__name__})"
    if digest != expected:
        return None, "digest mismatch (the file was corrupted or edited, or belongs to another task)"
    if d.get("key") != key:
        return None, "written for another task"
    if d.get("status") == "error":
        return None, ""
    if d.get("status") != "ok":
        return None, f"unknown status {d.get('status')!r}"
    if not isinstance(d.get("task"), dict):
        return None, "no task"
    m = d.get("metrics")
    if not isinstance(m, dict):
        return None, "no metrics" if m is None else f"metrics are a {type(m).__name__}, not an object"
    m = {k: _unjson(v) for k, v in m.items()}
    why = impossible_metrics(PROTOCOLS[task.env_id], m)
    if why:
        return None, f"impossible metrics: {why}"
    if task.record and not isinstance(d.get("trace"), dict):
        return None, "no trace (needed for the plots)"
    d["metrics"] = m
    return d, ""


def load_cached(out: str | os.PathLike, task: EpisodeTask) -> dict | None:
    """The usable cached result of ``task`` or None (see :func:`check_cached`)."""
    return check_cached(out, task)[0]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def _unjson(v: Any) -> Any:
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return v


def store(out: str | os.PathLike, res: dict) -> None:
    r = _jsonable({k: v for k, v in res.items() if k not in ("wall_s", "digest")})
    r["digest"] = cache_digest(res["key"], r)
    atomic.write_json(cache_dir(out) / f"{res['key']}.json", r)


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


def metric_names(proto: EnvProtocol) -> list[str]:
    names = [proto.primary] + [m for m in GENERIC_METRICS if m != proto.primary]
    names += [n for n, _, _ in PAPER_METRICS.get(proto.plant, ())]
    return names


def aggregate(plans: list[EnvPlan], tasks: list[EpisodeTask], results: dict[str, dict]) -> dict:
    """The leaderboard as plain data (see :mod:`eval.report` for its layout)."""
    by_key = {t.key(): t for t in tasks}
    envs: dict[str, Any] = {}
    for plan in plans:
        p = plan.proto
        env_out: dict[str, Any] = {
            "env_id": p.env_id, "plant": p.plant, "title": p.title, "status": plan.status,
            "primary": p.primary, "primary_definition": p.primary_definition, "primary_unit": p.primary_unit,
            "units": metric_units(p), "metrics": metric_names(p), "entries": list(plan.entries), "suites": {},
            "traces": {},
        }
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
                for entry in plan.entries:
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
                    ok = [e for e in eps if e["status"] == "ok"]
                    stats = {m: _stats([e["metrics"][m] for e in ok if e["metrics"].get(m) is not None])
                             for m in metric_names(p)}
                    errors = [e["error"] for e in eps if e["status"] != "ok"]
                    sc_out["entries"][entry] = {
                        "n_episodes": len(eps), "n_ok": len(ok), "n_errors": len(errors),
                        "n_success": int(sum(e["metrics"].get("success", 0.0) for e in ok)),
                        "error": errors[0] if errors else "", "stats": stats, "episodes": eps,
                    }
            s_out["ranking"] = rank(p, s_out, plan.entries)
    _ = by_key
    return envs


def rank(p: EnvProtocol, s_out: dict, entries: list[str]) -> list[dict]:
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
    ok.sort(key=lambda r: (-r["success_rate"], r["score"], r["entry"]))
    prev, prev_rank = None, 0
    for i, r in enumerate(ok):
        k = (r["success_rate"], r["score"])
        r["rank"] = prev_rank if k == prev else i + 1
        prev, prev_rank = k, r["rank"]
    for r in ok:
        r["tie"] = sum(1 for q in ok if q["rank"] == r["rank"]) > 1
        if r["error"] == "" and r["n_success"] < r["n_episodes"]:
            r["status"] = f"unsuccessful in {r['n_episodes'] - r['n_success']}/{r['n_episodes']} episodes (terminated or diverged)"
        else:
            r["status"] = "ok"
    bad.sort(key=lambda r: r["entry"])
    for r in bad:
        r["rank"] = None
        r["tie"] = False
        r["status"] = f"failed ({r['n_errors']}/{r['n_episodes']} episodes): {r['error'] or 'no score'}"
    return ok + bad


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
    from eval import report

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
    report.write_all(out, header, envs, plots=cfg.plots, wall_start=t0)
    header["wall_time_s"] = round(time.perf_counter() - t0, 1)
    return LeaderboardResult(header, envs, out, len(tasks), n_cached, wall, warnings)
