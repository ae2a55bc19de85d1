"""Learning curves of training runs (issue #19): ``smc-eval curves --runs RUN_DIR ... --out DIR``
(or ``python -m eval.curves ...``).

Every saved checkpoint (``RUN_DIR/checkpoints/step_<N>/``, :mod:`train.checkpoint`) of every run
is scored offline; runs are grouped by (plant, method), the method read from ``run.json`` and
``config.yml``: ``residual-zero`` (a residual id, no ``warm_start``), ``residual-warm`` (with one),
``rl-<algo>`` (a plain id: pure RL). The protocol (docs/curves.md#protocol):

* scenarios: the plant's ``heldout`` suite (``--suite paper``: its paper scenarios), the strata;
* seeds: ``CURVE_SEED_BASE + i`` = 300000+i, i < ``--episodes``, per stochastic scenario (a
  deterministic one runs once, as in the leaderboard): disjoint from training (0-899), selection
  (900-999), the held-out suite (100000+), the paper suite and acceptance grid (200000+); a run
  whose recorded seeds overlap them is refused;
* metric: the protocol's primary one (cart-pole IAE [rad s], QTR ISE [deg^2 s], hover MQE
  [deg^2]), as the leaderboard computes it (:func:`eval.acceptance.policy_episode`);
* a curve point (method, agent steps): the mean over scenarios of each scenario's mean over the
  (training seed, episode) units, with its 95 % stratified bootstrap interval
  (:func:`eval.stats.stratified_bootstrap_ci`: fixed seed, 2000 resamples); the base SMC scored
  the same way on the same seeds; ``control_steps = agent_steps * agent_period``.

Nothing read runs code: weights through :func:`agents.checkpoint.read_checkpoint` (bounded,
``weights_only``), how the model acts from the run's plain-JSON sidecar ``model.zip.json``, each
checkpoint's own VecNormalize statistics from ``arrays.npz`` (``allow_pickle=False``): checkpoint
N is what ``agents.load_run(run, env, step=N)`` loads (:func:`agents.runs.checkpoint_spec`). Every
checkpoint is loaded and built before any episode, so a tampered one refuses the command.
Outputs: ``<plant>_curves.csv`` (a row per episode), ``<plant>_curves_summary.csv`` (a row per
point and per base), ``<plant>_curves.png`` (:mod:`eval.curve_plot`), ``cache/<key>.json`` (one
checkpoint's or base's scores, keyed by sha256, spec, plan and code; re-used by a re-run), all
byte-identical from run to run. Multi-agent USV runs are refused (no single-env sidecar).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.runs import checkpoint_spec, run_spec, run_steps
from eval import checkpoints as ck_io  # the safe readers of agents.checkpoint / agents.runs
from eval.acceptance import PLAIN_IDS, _one_thread, policy_episode
from eval.cache import cache_digest
from eval.protocol import get_protocol
from eval.stats import N_RESAMPLES, SEED, stratified_bootstrap_ci
from smc_gym import atomic
from smc_gym._cli import field_docs as _field_docs
from smc_gym.errors import ConfigError

CURVE_SEED_BASE = 300_000
MAX_CURVE_EPISODES = 1000  # seeds 300000..300999
DEFAULT_EPISODES = 5
METHOD_ORDER = ("residual-zero", "residual-warm", "rl-ppo", "rl-sac", "rl-td3")
MAX_RUN_FILE_BYTES = 64 * 1024 * 1024  # run.json, state.json, arrays.npz, a cache entry
CACHE_FORMAT = 1
EPISODE_COLUMNS = ("method", "seed", "run", "agent_steps", "control_steps", "scenario", "episode_seed", "metric",
                   "value", "success")
SUMMARY_COLUMNS = ("method", "agent_steps", "control_steps", "metric", "mean", "ci_low", "ci_high", "n", "n_seeds",
                   "success_rate")
PLANT_OF = {env_id: plant for plant, env_id in PLAIN_IDS.items()}  # plain env id -> plant


class CurveError(ConfigError):
    """A run folder, checkpoint or argument the curves cannot use (found before any episode)."""


# ------------------------------------------------------------------------------ run folders
@dataclass(frozen=True)
class Checkpoint:
    """One saved checkpoint: its agent steps, ``model.zip`` (and sha256) and how it acts."""

    step: int
    zip_path: str
    sha256: str
    spec: ck_io.CheckpointSpec


@dataclass(frozen=True)
class CurveRun:
    """A run folder as the curves see it."""

    path: str
    name: str
    plant: str
    env_id: str  # the plain env the policy acts on
    method: str
    seed: int
    agent_period: int
    base: str  # the base SMC of the plant line (a pure-RL run: its plant's default residual base)
    used_seeds: frozenset[int]
    checkpoints: tuple[Checkpoint, ...]


def _bounded_bytes(path: Path, what: str) -> bytes:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise CurveError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from exc
    if size > MAX_RUN_FILE_BYTES:
        raise CurveError(f"{path}: the {what} is {size} bytes, over the limit of {MAX_RUN_FILE_BYTES}")
    return path.read_bytes()


def _json_file(path: Path, what: str) -> Any:
    try:
        return ck_io.load_json(_bounded_bytes(path, what), str(path), MAX_RUN_FILE_BYTES)
    except ValueError as exc:
        raise CurveError(f"{path}: the {what} is not plain JSON: {exc}") from exc


def method_of(meta: dict, cfg: dict) -> str:
    """``residual-zero`` / ``residual-warm`` / ``rl-<algo>`` of a run (see the module docstring)."""
    kind = meta["spec"].get("kind")
    if kind == "residual":
        return "residual-warm" if cfg.get("warm_start") else "residual-zero"
    if kind == "rl":
        return f"rl-{str(meta.get('algo', '')).lower()}"
    raise CurveError(f"run kind {kind!r} has no learning curve here (multi-agent runs keep no single-env sidecar); "
                     f"curves take residual and pure-RL runs of smc_gym ids")


def _list_checkpoints(run_dir: Path) -> tuple[Checkpoint, ...]:
    """Every complete checkpoint, its zip and spec as :func:`agents.load_run` ``step=`` loads it
    (:func:`agents.runs.checkpoint_spec`: the checkpoint's own normalisation statistics)."""
    out = []
    for step in run_steps(run_dir):
        try:
            zip_path, spec = checkpoint_spec(run_dir, step)
        except (ValueError, FileNotFoundError) as exc:
            raise CurveError(" ".join(str(exc).split())) from exc
        out.append(Checkpoint(step, zip_path, ck_io.file_sha256(zip_path), spec))
    return tuple(out)


def read_run(run_dir: str | os.PathLike) -> CurveRun:
    """Read and check a run folder (see the module docstring); :class:`CurveError` naming the file."""
    from smc_gym.registration import RESIDUAL_ENVS
    from smc_gym.yamlio import load_yaml_file

    d = Path(run_dir)
    if not (d / "run.json").is_file() or not (d / "config.yml").is_file():
        raise CurveError(f"{str(d)!r} is not a run folder of smc-train (no run.json/config.yml)")
    meta = _json_file(d / "run.json", "run record")
    cfg = load_yaml_file(d / "config.yml")
    if not isinstance(meta, dict) or not isinstance(meta.get("spec"), dict) or not isinstance(cfg, dict):
        raise CurveError(f"{d}: run.json/config.yml are not smc-train's mappings")
    method = method_of(meta, cfg)
    try:
        spec = run_spec(d)
    except FileNotFoundError as exc:
        raise CurveError(str(exc)) from exc
    plant = PLANT_OF.get(spec.env_id)
    if plant is None:
        raise CurveError(f"{d}: env {spec.env_id!r} has no evaluation protocol; known: {sorted(PLANT_OF)}")
    base = spec.base if spec.residual else next(b for rid, (pid, b, _s, _p) in RESIDUAL_ENVS.items() if pid == spec.env_id)
    seeds = meta.get("seeds") or {}
    lo, hi = seeds.get("train_seed_range") or (0, 900)
    used = set(range(int(lo), int(hi))) | {int(s) for _, s in seeds.get("eval_plan") or []}
    cks = _list_checkpoints(d)
    if not cks:
        raise CurveError(f"{d}: no complete checkpoint under checkpoints/ (train with --checkpoint-freq)")
    return CurveRun(str(d), d.name, plant, spec.env_id, method, int(meta.get("seed", 0)), int(spec.agent_period),
                    str(base), frozenset(used), cks)


def check_loadable(run: CurveRun) -> None:
    """Load every checkpoint's weights and build its policy on the plain env (no episode)."""
    import gymnasium as gym

    import smc_gym  # noqa: F401 - registers the ids

    env = gym.make(run.env_id, disable_env_checker=True)
    try:
        for ck in run.checkpoints:
            try:
                ck_io.build_policy(ck_io.read_checkpoint(ck.zip_path, expected_sha256=ck.sha256), ck.spec, env, where=ck.zip_path)
            except (ValueError, RuntimeError) as exc:
                raise CurveError(f"{ck.zip_path}: refused: {' '.join(str(exc).split())[:400]}") from exc
    finally:
        env.close()


# ------------------------------------------------------------------------------ the plan
def curve_seeds(n: int) -> list[int]:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_CURVE_EPISODES:
        raise CurveError(f"--episodes must be an integer in [1, {MAX_CURVE_EPISODES}], got {n!r}")
    return [CURVE_SEED_BASE + i for i in range(n)]


def plant_plan(plant: str, suite: str, n: int) -> list[tuple[str, str, list[int]]]:
    """[(scenario, scenario version, seeds)] of a plant: the suite's scenarios, ``n`` seeds each
    when stochastic, one otherwise."""
    from eval.planning import _probe_env
    from smc_gym.scenarios import get_scenario

    proto = get_protocol(PLAIN_IDS[plant])
    seeds = curve_seeds(n)
    out = []
    for s in proto.scenarios(suite):
        stochastic, _ = _probe_env(proto, s)
        out.append((s, str(get_scenario(s, plant).version), seeds if stochastic else seeds[:1]))
    return out


def _key(what: dict, plan: list, fingerprint: dict) -> str:
    blob = json.dumps({"format": CACHE_FORMAT, "what": what, "plan": plan, "code": fingerprint},
                      sort_keys=True, separators=(",", ":"), default=list)
    return hashlib.sha256(blob.encode()).hexdigest()


def _cached(path: Path, key: str, plan: list) -> list[list] | None:
    """The episodes ``[[scenario, seed, value, success], ...]`` of a valid cache entry, else None."""
    if not path.is_file():
        return None
    try:
        d = ck_io.load_json(_bounded_bytes(path, "cache entry"), str(path), MAX_RUN_FILE_BYTES)
        eps = d["content"]["episodes"]
        ok = (d.get("digest") == cache_digest(key, d["content"])
              and [e[:2] for e in eps] == [[s, sd] for s, _v, seeds in plan for sd in seeds]
              and all(isinstance(e[2], float) and np.isfinite(e[2]) and e[3] in (0.0, 1.0) for e in eps))
    except (ValueError, KeyError, TypeError, IndexError, CurveError):
        ok = False
    if not ok:
        warnings.warn(f"{path} is damaged or not this plan's: recomputed", stacklevel=2)
        return None
    return eps


# ------------------------------------------------------------------------------ episodes
_WEIGHTS: dict[str, dict] = {}  # per-process cache of loaded weights (pure data)


def _episode(task: tuple) -> tuple[float, float]:
    """(primary metric, success) of one episode ``(env_id, entry, scenario, seed)``: ``entry`` a
    base SMC name or ``(zip path, sha256, spec dict)`` of a checkpoint."""
    env_id, entry, scenario, seed = task
    if not isinstance(entry, str):
        path, sha, spec_d = entry
        if sha not in _WEIGHTS:
            _WEIGHTS[sha] = ck_io.read_checkpoint(path, expected_sha256=sha)
        spec, weights = ck_io.CheckpointSpec.from_dict(spec_d), _WEIGHTS[sha]

        def entry(env):
            return ck_io.build_policy(weights, spec, env)
    m = policy_episode(env_id, entry, {"scenario": scenario}, int(seed))
    if not np.isfinite(m["primary"]):
        raise FloatingPointError(f"{scenario} seed {seed}: primary metric {m['primary']!r} is not finite")
    return float(m["primary"]), float(m["success"])


def _run_episodes(tasks: list[tuple], workers: int, progress: bool) -> Iterator[tuple[float, float]]:
    """The episodes' results in the order of ``tasks`` (each episode builds its own env and
    policy: the numbers do not depend on ``workers``)."""
    bar = None
    if progress and tasks:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc="curve episodes", unit="ep", file=sys.stderr)
    try:
        if workers > 1 and len(tasks) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"), initializer=_one_thread) as ex:
                for r in ex.map(_episode, tasks):
                    bar is not None and bar.update()
                    yield r
        else:
            _one_thread()
            for t in tasks:
                r = _episode(t)
                bar is not None and bar.update()
                yield r
    finally:
        if bar is not None:
            bar.close()


# ------------------------------------------------------------------------------ the curves
@dataclass
class CurvesConfig:
    """Arguments of ``python -m eval.curves`` (each field is one ``--flag``)."""

    runs: list[str] = field(default_factory=list)
    """smc-train run folders (one per method and training seed; every checkpoint is a curve point)."""
    out: str = "results/curves"
    """Output folder: <plant>_curves.csv, <plant>_curves_summary.csv, <plant>_curves.png, cache/."""
    episodes: int = DEFAULT_EPISODES
    """Evaluation seeds (300000+i) per stochastic scenario, an integer in [1, 1000]."""
    suite: str = "heldout"
    """Scenarios (the bootstrap strata): "heldout" (randomised) or "paper" (eval.protocol)."""
    workers: int = 1
    """Worker processes, >= 1 (the numbers do not depend on it)."""
    plots: bool = True
    """Write the PNG figures (--no-plots: skip them)."""
    progress: bool = False
    """Show a progress bar (the command line does)."""


@dataclass
class CurvesResult:
    files: list[str] = field(default_factory=list)
    n_computed: int = 0  # episodes run
    n_cached: int = 0  # episode rows re-used from the cache


def _fmt(v: Any) -> str:
    return repr(float(v)) if isinstance(v, float) else str(v)  # repr: the shortest exact decimal


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows([_fmt(r.get(c, "")) for c in columns] for r in rows)
    atomic.write_text(path, buf.getvalue())


def summarize(episodes: list[dict], metric: str) -> list[dict]:
    """One row per (method, agent steps) and per base: mean over scenarios of the scenario means
    and its stratified bootstrap 95 % interval over the (training seed, episode) units."""
    groups: dict[tuple, list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["method"], e["agent_steps"], e["control_steps"]), []).append(e)
    rows = []
    for (method, steps, csteps), eps in groups.items():
        strata: dict[str, list[float]] = {}
        for e in eps:
            strata.setdefault(e["scenario"], []).append(e["value"])
        ci = stratified_bootstrap_ci(strata)
        rows.append({"method": method, "agent_steps": steps, "control_steps": csteps, "metric": metric,
                     "mean": ci.estimate, "ci_low": ci.low, "ci_high": ci.high, "n": len(eps),
                     "n_seeds": len({e["seed"] for e in eps}), "success_rate": float(np.mean([e["success"] for e in eps]))})
    return rows


def _order(row: dict) -> tuple:
    m = row["method"]
    return (m.startswith("base"), METHOD_ORDER.index(m) if m in METHOD_ORDER else len(METHOD_ORDER), m,
            *(-1 if row.get(k, "") == "" else row[k] for k in ("seed", "agent_steps")),
            row.get("scenario", ""), row.get("episode_seed", 0))


def _check_runs(cfg: CurvesConfig) -> tuple[list[CurveRun], dict[str, list]]:
    if cfg.suite not in ("heldout", "paper"):
        raise CurveError(f"--suite must be 'heldout' or 'paper', got {cfg.suite!r}")
    if isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int) or cfg.workers < 1:
        raise CurveError(f"--workers must be an integer >= 1, got {cfg.workers!r}")
    curve_seeds(cfg.episodes)
    if not cfg.runs:
        raise CurveError("--runs: give at least one run folder")
    runs = [read_run(r) for r in cfg.runs]
    seen: dict[tuple, str] = {}
    for r in runs:
        k = (r.plant, r.method, r.seed)
        if k in seen:
            raise CurveError(f"runs {seen[k]} and {r.path} are both {r.plant} {r.method} seed {r.seed}: give one per seed")
        seen[k] = r.path
    plans = {p: plant_plan(p, cfg.suite, cfg.episodes) for p in sorted({r.plant for r in runs})}
    for r in runs:
        overlap = sorted(r.used_seeds & {s for _, _, seeds in plans[r.plant] for s in seeds})
        if overlap:
            raise CurveError(f"{r.path}: curve seeds {overlap[:5]} were used in its training or selection")
        check_loadable(r)  # every checkpoint accepted or refused before any episode runs
    return runs, plans


def _entries(runs: list[CurveRun], plans: dict[str, list]) -> list[tuple[str, dict, str, Any]]:
    """(plant, csv label, cache key, episode entry) of every checkpoint and base SMC."""
    from eval.planning import code_fingerprint

    fp = code_fingerprint()
    out = []
    for r in runs:
        for ck in r.checkpoints:
            spec_d = ck.spec.to_dict()
            label = {"method": r.method, "seed": r.seed, "run": r.name, "agent_steps": ck.step,
                     "control_steps": ck.step * r.agent_period}
            key = _key({"sha256": ck.sha256, "spec": spec_d, "env_id": r.env_id}, plans[r.plant], fp)
            out.append((r.plant, label, key, (ck.zip_path, ck.sha256, spec_d)))
    for plant, base in sorted({(r.plant, r.base) for r in runs}):
        label = {"method": f"base {base}", "seed": "", "run": "", "agent_steps": "", "control_steps": ""}
        out.append((plant, label, _key({"base": base, "env_id": PLAIN_IDS[plant]}, plans[plant], fp), base))
    return out


def run_curves(cfg: CurvesConfig) -> CurvesResult:
    """Check, score (re-using the cache), aggregate and write the curves (module docstring)."""
    runs, plans = _check_runs(cfg)
    entries = _entries(runs, plans)
    out, res = Path(cfg.out), CurvesResult()
    cache = out / "cache"
    scored: dict[str, list[list]] = {}
    todo: list[tuple[str, tuple]] = []
    pending: set[str] = set()
    for plant, _label, key, entry in entries:  # runs with identical checkpoints share one entry
        if key not in scored:
            got = _cached(cache / f"{key}.json", key, plans[plant])
            scored[key] = got or []
            if got is None:
                pending.add(key)
                todo += [(key, (PLAIN_IDS[plant], entry, s, sd)) for s, _v, seeds in plans[plant] for sd in seeds]
        res.n_cached += 0 if key in pending else len(scored[key])
    want = {k: sum(1 for kk, _ in todo if kk == k) for k, _ in todo}
    for (key, task), (value, success) in zip(todo, _run_episodes([t for _, t in todo], cfg.workers, cfg.progress)):
        scored[key].append([task[2], task[3], value, success])
        if len(scored[key]) == want[key]:  # an entry is cached as soon as its episodes are done
            content = {"episodes": scored[key]}
            atomic.write_run_json(cache / f"{key}.json", {"content": content, "digest": cache_digest(key, content)})
    res.n_computed = len(todo)
    for plant in plans:
        proto = get_protocol(PLAIN_IDS[plant])
        eps = sorted((dict(label, scenario=s, episode_seed=sd, metric=proto.primary, value=v, success=ok)
                      for p, label, key, _ in entries if p == plant for s, sd, v, ok in scored[key]), key=_order)
        summary = sorted(summarize(eps, proto.primary), key=_order)
        for name, cols, rows in (("curves", EPISODE_COLUMNS, eps), ("curves_summary", SUMMARY_COLUMNS, summary)):
            _write_csv(out / f"{plant}_{name}.csv", cols, rows)
            res.files.append(str(out / f"{plant}_{name}.csv"))
        if cfg.plots:
            from eval.curve_plot import plot_curves

            periods = {r.method: r.agent_period for r in runs if r.plant == plant}
            res.files.append(str(plot_curves(out / f"{plant}_curves.png", proto, summary, periods, cfg.suite, cfg.episodes)))
    return res


# ------------------------------------------------------------------------------ the CLI
def build_parser(prog: str = "python -m eval.curves") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    docs = _field_docs(CurvesConfig)
    p.add_argument("--runs", nargs="+", required=True, metavar="RUN_DIR", help=docs["runs"])
    p.add_argument("--out", default=CurvesConfig.out, help=docs["out"] + f" (default: {CurvesConfig.out})")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help=docs["episodes"] + f" (default: {DEFAULT_EPISODES})")
    p.add_argument("--suite", choices=("heldout", "paper"), default="heldout", help=docs["suite"])
    p.add_argument("--workers", type=int, default=1, help=docs["workers"])
    p.add_argument("--no-plots", dest="plots", action="store_false", help="Skip the PNG figures.")
    return p


def main(argv: list[str] | None = None, prog: str = "python -m eval.curves") -> int:
    """``python -m eval.curves ...`` (also ``smc-eval curves ...``, ``prog`` naming it in messages):
    0 when written, 2 for a refused argument or run folder."""
    cfg = CurvesConfig(**vars(build_parser(prog).parse_args(argv)), progress=True)
    try:
        res = run_curves(cfg)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:  # an episode gave a non-finite metric: finished entries are cached
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    print(f"{res.n_computed} episodes run, {res.n_cached} from cache (bootstrap: {N_RESAMPLES} resamples, seed {SEED})")
    print("\n".join(res.files))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
