"""The shipped-policy acceptance grid (issue #6): a shipped policy is compared with its base on
each paper scenario at the corners and midpoint of the trained range of every randomised
factor, one deterministic episode per (setting, seed), with the metrics the leaderboard
computes (:func:`eval.episodes.episode_metrics` under the env's protocol).

The grid (:data:`ACCEPTANCE_SETTINGS`, also :func:`acceptance_settings`) reads the scenarios'
data, so it is built on first use, not at import. :func:`record_shipped_eval` writes the
``eval.json`` next to a shipped policy's weights that tests/test_shipped_policies.py reproduces.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from eval.provenance import versions
from smc_gym import atomic
from smc_gym.errors import ConfigError

PLAIN_IDS = {"cartpole": "smc_gym/CartPole-v0", "qtr": "smc_gym/QTRAttitude-v0",
             "hover": "smc_gym/QuanserHover3DOF-v0", "usv": "smc_gym/USVFormation-v0"}
PAPER_SCENARIOS = {
    "cartpole": ("cartpole_paper_case1", "cartpole_paper_case2"),
    "qtr": ("qtr_step", "qtr_step_paper_scale"),
    "hover": ("hover_stab_mstw_ic", "hover_stab_stw_ic", "hover_track", "hover_motor_off", "hover_mass_manual"),
    "usv": ("usv_paper_ex1", "usv_paper_ex1_pos", "usv_paper_ex1_alt4"),
}
# Evaluation seeds of the recorded shipped-policy metrics (eval.json): the leaderboard's paper
# seed 200000 (eval.protocol.PAPER_SEED_BASE), disjoint from the training episode seeds
# (train_seed_range, [0, 900)) and from the periodic-evaluation seeds ([900, 1000)).
SHIPPED_EVAL_SEEDS = (200_000,)


def scenario_setting(plant: str, scenario: str, key: str) -> float:
    """The value a scenario gives the env kwarg ``key`` (its own settings, else the env's schema
    default), e.g. 1.0 for ``qtr_step``'s disturbance_scale and pi/180 for ``qtr_step_paper_scale``."""
    from smc_gym.scenarios import get_scenario

    v = get_scenario(scenario, plant).settings.get(key)
    if v is None:
        cls = gym.spec(PLAIN_IDS[plant]).entry_point
        mod, name = cls.split(":")
        import importlib

        env_cls = getattr(importlib.import_module(mod), name)
        schema = getattr(env_cls, "schema", None)
        if schema is None:  # the USV single-agent view: its parallel env's schema
            from smc_gym.envs.usv_formation import USVFormationParallelEnv

            schema = USVFormationParallelEnv.schema
        v = schema[key].default
    return float(v)


def _grid(plant: str, extra: tuple[str, tuple[float, ...]] | None) -> list[dict[str, Any]]:
    # disturbance_scale passed to the env REPLACES the scenario's own value, so the grid's
    # factor ds multiplies the scenario's disturbance_scale (read from the scenario data):
    # qtr_step_paper_scale (Delta M scaled by pi/180) is run at ds * pi/180, not at ds
    out = []
    for sc in PAPER_SCENARIOS[plant]:
        own = scenario_setting(plant, sc, "disturbance_scale")
        for ds in (0.0, 1.0, 2.0):
            for x in (extra[1] if extra else (None,)):
                st = {"scenario": sc, "disturbance_scale": ds * own}
                if extra:
                    st[extra[0]] = x
                out.append(st)
    return out


# Settings on which a shipped policy is compared with its base (issue #6 acceptance): each


_SETTINGS: dict[str, list[dict[str, Any]]] | None = None


def acceptance_settings() -> dict[str, list[dict[str, Any]]]:
    """Settings on which a shipped policy is compared with its base (issue #6 acceptance): each
    paper scenario at the corners and midpoint of the trained range of every randomised factor
    (built once, on first use; the same dict every call)."""
    global _SETTINGS
    if _SETTINGS is None:
        _SETTINGS = {
            "cartpole": _grid("cartpole", ("uncertainty_scale", (0.0, 1.0, 1.5))),
            "qtr": _grid("qtr", ("inertia_scale", (0.82, 1.0, 1.18))),
            "hover": _grid("hover", ("inertia_scale", (0.85, 1.0, 1.15))),
            "usv": _grid("usv", None),
        }
    return _SETTINGS


def __getattr__(name: str):
    if name == "ACCEPTANCE_SETTINGS":  # built on first use (it reads the scenarios' data)
        return acceptance_settings()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def policy_episode(env_id: str, policy_name: str | Callable[[gym.Env], Any], setting: dict[str, Any],
                   seed: int) -> dict[str, Any]:
    """Metrics of one deterministic episode of a registered policy (or of ``policy_name(env)``
    when it is a factory, e.g. a run folder not shipped yet), computed exactly as the
    leaderboard does (:func:`eval.episodes.episode_metrics` under the env's protocol):
    ``primary`` (the protocol's primary metric: cart-pole IAE, QTR ISE, hover MQE, USV IAE_z),
    ``ci`` (its chattering index), ``iae``, ``ise``, ``mqe``, ``return``, ``success``."""
    import agents
    from eval.episodes import episode_metrics as lb_metrics
    from eval.protocol import get_protocol
    from smc_gym.rollout import rollout
    from smc_gym.scenarios import get_scenario

    proto = get_protocol(env_id)
    env = gym.make(env_id, disable_env_checker=True, **setting)
    try:
        pol = agents.make_policy(policy_name, env) if isinstance(policy_name, str) else policy_name(env)
        keys = tuple(proto.info_keys) + (("formation_error",) if proto.error_source == "formation_error" else ())
        traj = rollout(env, pol, seed=int(seed), info_keys=keys)
        m = lb_metrics(traj, proto, env, get_scenario(setting["scenario"], proto.plant))
    finally:
        env.close()
    out = {"primary_metric": proto.primary, "primary": float(m[proto.primary]), "ci": float(m["ci"])}
    out.update({k: float(m[k]) for k in ("iae", "ise", "mqe", "success")})
    out["return"] = float(np.sum(traj.rewards))
    out["steps"] = int(traj.n_steps)
    return out


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _episode_task(task: tuple) -> dict[str, Any]:
    return policy_episode(*task)


def grid_eval(plant: str, policy_names: list[str], seeds: list[int] = SHIPPED_EVAL_SEEDS,
              settings: list[dict] | None = None, workers: int = 1) -> list[dict[str, Any]]:
    """Rows {setting, policy, seed, primary, ci, ...} over the acceptance settings; ``workers``
    > 1 runs the episodes in that many processes (each episode builds its own env and policy,
    so the numbers do not depend on it)."""
    keys = [(dict(st), name, int(s)) for st in settings or acceptance_settings()[plant] for name in policy_names for s in seeds]
    tasks = [(PLAIN_IDS[plant], name, st, s) for st, name, s in keys]
    if workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"), initializer=_one_thread) as ex:
            ms = list(ex.map(_episode_task, tasks))
    else:
        ms = [_episode_task(t) for t in tasks]
    return [{"setting": st, "policy": name, "seed": s, **m} for (st, name, s), m in zip(keys, ms)]


def record_shipped_eval(plant: str, kind: str, base: str | None = None, folder: str | Path | None = None,
                        seeds: tuple[int, ...] = SHIPPED_EVAL_SEEDS, workers: int = 1) -> dict[str, Any]:
    """Run the shipped ``<plant>/<kind>`` (and its base) over the acceptance settings on the
    evaluation seeds and write ``eval.json`` next to the weights: the numbers
    tests/test_shipped_policies.py reproduces and judges the acceptance on."""
    from agents.learned import TRAINED_DIR

    folder = Path(folder) if folder else TRAINED_DIR / f"{plant}_{kind}"
    meta = json.loads((folder / "run.json").read_text())
    lo, hi = meta["seeds"]["train_seed_range"] or (0, 900)
    used = set(range(int(lo), int(hi))) | {int(s) for _, s in meta["seeds"].get("eval_plan") or []}
    if used & set(seeds):
        raise ConfigError(f"evaluation seeds {sorted(used & set(seeds))} were used in training")
    names = [f"{plant}/{kind}"] + ([base] if base else [])
    t0 = time.time()
    rows = grid_eval(plant, names, seeds=list(seeds), workers=workers)
    from eval.protocol import get_protocol

    proto = get_protocol(PLAIN_IDS[plant])
    rec = {
        "protocol": f"one deterministic episode per (setting, seed) on the evaluation seeds {list(seeds)} (disjoint "
                    f"from the training seeds [{lo}, {hi}) and the periodic-evaluation seeds); metrics as the "
                    f"leaderboard computes them (eval.episodes.episode_metrics): primary = {proto.primary}: "
                    f"{proto.primary_definition}; ci = chattering index ({proto.ci_mode} over channels, {proto.ci_unit})",
        "policy": f"{plant}/{kind}",
        "base": base,
        "seeds": list(seeds),
        "primary_metric": proto.primary,
        "tolerance": {"rtol": 1e-6, "atol": 1e-12},
        "wall_time_s": time.time() - t0,
        "rows": rows,
        "versions": versions(),
    }
    atomic.write_run_json(folder / "eval.json", rec)  # in the layout of smc-train's run files
    return rec


def heldout_stats(plant: str, names: list[str], seeds: list[int], scenario_suffix: str = "_randomized") -> list[dict[str, Any]]:
    """Mean and 95 % t-interval of IAE/CI per acceptance setting on the randomised-start variant
    of each paper scenario (seeds from the evaluation range, never used in training)."""
    t975 = {5: 2.776, 10: 2.262, 20: 2.093, 30: 2.045}  # t quantiles (n - 1 dof); 1.96 otherwise
    out = []
    for st in acceptance_settings()[plant]:
        st2 = dict(st, scenario=st["scenario"] + scenario_suffix)
        for name in names:
            ms = [policy_episode(PLAIN_IDS[plant], name, st2, s) for s in seeds]
            row = {"setting": st2, "policy": name, "n": len(seeds)}
            for k in ("iae", "ci"):
                v = np.array([m[k] for m in ms])
                half = t975.get(len(v), 1.96) * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
                row[k] = float(v.mean())
                row[k + "_ci95"] = float(half)
            row["iae_per_seed"] = [m["iae"] for m in ms]
            row["ci_per_seed"] = [m["ci"] for m in ms]
            out.append(row)
    return out
