"""Leaderboard planning: the run's arguments (:class:`LeaderboardConfig`), their checks before
any episode runs (:func:`validate_config`, :func:`check_out`, :func:`probe_user_entry`: a bad
argument raises :class:`InvalidArgument` naming it), the code identity and the episode plan
(:func:`plan_env`, :func:`plan_tasks`). Importable from :mod:`eval.leaderboard` too."""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eval.cache import cache_dir
from eval.episodes import EpisodeTask, close_quietly, make_entry_policy, make_env
from eval.protocol import MAX_EPISODES, PROTOCOLS, SUITES, EnvProtocol, suite_seeds
from eval.trajectories import DIRNAME as TRAJECTORY_DIR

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
    # seed groups: {base: [base#k, ...]} (:func:`seed_groups`); a base is a row of the
    # leaderboard computed over its seeds' episodes, never run itself
    groups: dict[str, list[str]] = field(default_factory=dict)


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
    """Create ``out`` (and its cache/trajectories/plots folders) and write and delete a probe file in each,
    so that an ``--out`` that cannot be written is refused before any episode runs."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidArgument(f"--out {out}: exists and is not a folder")
    for d in [out, cache_dir(out), out / TRAJECTORY_DIR] + ([out / "plots"] if plots else []):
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


def seed_groups(names: list[str]) -> dict[str, list[str]]:
    """``{base: [base#k, ...]}`` (ascending k) for every ``base`` that at least two of ``names``
    share as seed entries (``agents.registry.seed_of``); one seed name alone forms no group."""
    from agents.registry import seed_of

    by: dict[str, list[tuple[int, str]]] = {}
    for n in names:
        got = seed_of(n)
        if got is not None:
            by.setdefault(got[0], []).append((got[1], n))
    return {b: [n for _, n in sorted(v)] for b, v in by.items() if len(v) >= 2}


def _with_groups(names: list[str], groups: dict[str, list[str]]) -> list[str]:
    """``names`` in order, each group's base once, before its first seed entry."""
    from agents.registry import seed_of

    out: list[str] = []
    for n in names:
        got = seed_of(n)
        if got is not None and got[0] in groups and got[0] not in out:
            out.append(got[0])
        if n not in out:
            out.append(n)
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
        # an entry with several seeds: its seed entries are run, its base row (= seed 0's name)
        # is computed over them (eval.leaderboard.aggregate); with one seed nothing changes
        plan.groups = seed_groups(plan.entries)
        plan.entries = _with_groups(plan.entries, plan.groups)
        for base, seeds in plan.groups.items():
            plan.entry_sources[base] = {"kind": "seed group", "seeds": list(seeds)}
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
        close_quietly(env)


def plan_tasks(plans: list[EnvPlan], fingerprint: dict) -> list[EpisodeTask]:
    tasks = []
    for plan in plans:
        if plan.status != "ok":
            continue
        p = plan.proto
        for suite, scens in plan.scenarios.items():
            for s in scens:
                for entry in (e for e in plan.entries if e not in plan.groups):
                    for j, seed in enumerate(plan.seeds[(suite, s)]):
                        tasks.append(EpisodeTask(
                            env_id=p.env_id, suite=suite, suite_version=p.suite_version(suite), scenario=s,
                            scenario_version=plan.scenario_versions[s], entry=entry, seed=seed,
                            duration=plan.duration, source=plan.entry_sources[entry], fingerprint=fingerprint,
                            record=(suite == "paper" and s == p.plot_scenario and j == 0),
                        ))
    return sorted(tasks, key=lambda t: t.sort_key)
