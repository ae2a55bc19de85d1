"""Periodic evaluation of a run: the fixed (scenario, seed) plan, one deterministic episode's
return / IAE / chattering index (through :mod:`smc_gym.metrics`), the :class:`Evaluator` that
aggregates them, and the selection score of ``best_model.zip``."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from smc_gym import metrics
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.envs import make_single_env
from train.run_config import RunConfig


def eval_plan(run: RunConfig | Mapping[str, Any]) -> list[tuple[str | None, int]]:
    """The fixed (scenario, seed) list of the periodic evaluation."""
    run = RunConfig.of(run)
    scen = run.eval_scenarios or run.train_scenarios or [None]
    lo, hi = run.eval_seeds or (900, 1000)
    seeds = list(range(int(lo), int(hi)))[: int(run.eval_episodes or 10)]
    return [(scen[i % len(scen)], s) for i, s in enumerate(seeds)]



def step_iae(e: Any, dt: float) -> float:
    """One step's share of the IAE: :func:`smc_gym.metrics.iae` of the step's error vector over
    the step's duration (an agent step may span ``agent_period`` control steps), i.e.
    ``dt * sum_i |e_i|``; summed over the steps in order, as the inline sum was."""
    return float(metrics.iae(e, dt))


def step_variation(u_prev: np.ndarray, u: np.ndarray) -> float:
    """One step's share of the chattering index's total variation: ``sum_i |u_i - u_prev_i|``
    (:func:`smc_gym.metrics.total_variation` of the two samples, summed over channels)."""
    return float(np.sum(metrics.total_variation(np.stack([u_prev, u]))))


def episode_metrics(env: gym.Env, predict: Callable[[np.ndarray], np.ndarray], seed: int) -> dict[str, float]:
    """Return (env reward), IAE of the tracked states, chattering index of the applied control.

    The IAE and the total variation are accumulated step by step (the agent steps need not
    be evenly spaced in time); the chattering index is the total variation over the
    episode's duration, as :func:`smc_gym.metrics.chattering_index` defines it."""
    base = env.unwrapped
    pos = list(getattr(base, "position_index", ()) or ())
    obs, info = env.reset(seed=seed)
    ret, iae, tv, n, u_prev, t_end = 0.0, 0.0, 0.0, 0, None, 0.0
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(predict(obs))
        ret += float(r)
        n += 1
        if pos:
            e = np.asarray(info["state"])[pos] - np.asarray(info["reference"]).reshape(-1)[: len(pos)]
            # agent steps may span agent_period control steps
            iae += step_iae(e, float(info["t"]) - t_end)
        t_end = float(info["t"])
        u = np.asarray(info["control"], dtype=np.float64)
        if u_prev is not None:
            tv += step_variation(u_prev, u)
        u_prev = u
        done = term or trunc
    return {"return": ret, "iae": iae, "ci": tv / max(t_end, 1e-12), "steps": n,
            "terminated": bool(term), "diverged": bool(info.get("diverged", False))}


class Evaluator:
    """Deterministic evaluation of the model on the fixed plan (single envs, env reward).

    ``episode(env, predict, seed) -> {"return", "iae", "ci", ...}`` scores one episode;
    the multi-agent evaluator overrides it and shares the aggregation.
    """

    episode = staticmethod(episode_metrics)

    def __init__(self, spec: dict[str, Any], run: RunConfig | Mapping[str, Any]) -> None:
        run = RunConfig.of(run)
        self.plan = eval_plan(run)
        self.envs: dict[Any, gym.Env] = {}
        erun = run
        if run.eval_env_kwargs:
            erun = run.replace(env_kwargs={**(run.env_kwargs or {}), **run.eval_env_kwargs})
        for sc, _ in self.plan:
            if sc not in self.envs:
                self.envs[sc] = make_single_env(spec, sc, erun, training=False)

    def __call__(self, model: Any) -> dict[str, Any]:
        from train.checkpoint import _vecnormalize

        vn = _vecnormalize(model.get_env())

        def predict(obs):
            o = vn.normalize_obs(obs) if vn is not None else obs
            a, _ = model.predict(o, deterministic=True)
            return a

        return self.evaluate(predict)

    def evaluate(self, predict: Callable[[np.ndarray], np.ndarray]) -> dict[str, Any]:
        """The plan's episodes under ``predict`` (agent observation -> agent action)."""
        rows = []
        with ck.rng_preserved():  # an evaluation never changes what the training draws
            for sc, seed in self.plan:
                m = self.episode(self.envs[sc], predict, seed)
                m.update(scenario=sc, seed=seed)
                rows.append(m)
        out = {k: float(np.mean([r[k] for r in rows])) for k in ("return", "iae", "ci")}
        out["return_std"] = float(np.std([r["return"] for r in rows]))
        # every episode's relative change counts alike (a 0.002 deg^2 track next to a 12 deg^2
        # recovery): the selection score of select_by: log_iae
        out["mean_log_iae"] = float(np.mean([np.log(max(float(r["iae"]), 1e-300)) for r in rows]))
        out["episodes"] = rows
        return out


def zero_action(space: gym.spaces.Box) -> Callable[[np.ndarray], np.ndarray]:
    """``predict`` of a zero residual (the base controller alone, bitwise): zeros of the
    action's shape, one row per observation row when the observations are a batch."""
    shape = tuple(space.shape)

    def predict(obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        lead = o.shape[:-1] if o.ndim > 1 else ()
        return np.zeros((*lead, *shape), dtype=space.dtype)

    return predict


def base_evaluation(spec: dict[str, Any], run: RunConfig | Mapping[str, Any], evaluator: Evaluator) -> dict[str, Any] | None:
    """The base SMC on the final evaluation's plan (same scenarios, seeds and env kwargs).

    Residual runs (single and multi-agent): the run's own evaluator under a zero residual,
    which reproduces the base controller bitwise. Pure RL on a plain id: the plant's residual
    id with its default base controller, zero residual, on the same plan. None when the plant
    has no residual id (nothing to compare with)."""
    import smc_gym

    if spec.get("kind") in ("residual", "multiagent"):
        ev = evaluator
        name = spec["base"]
    else:
        rid = next((r for r, v in smc_gym.RESIDUAL_ENVS.items() if v[0] == spec.get("env_id")), None)
        if rid is None:
            return None
        base_id, name, scale, period = smc_gym.RESIDUAL_ENVS[rid]
        bspec = {"kind": "residual", "env_id": rid, "base_id": base_id, "base": name, "scale": list(scale),
                 "agent_period": int(period)}
        ev = Evaluator(bspec, RunConfig.of(run).replace(obs_indices=None))
    env0 = next(iter(ev.envs.values()))
    space = env0.action_space(env0.possible_agents[0]) if callable(env0.action_space) else env0.action_space
    out = ev.evaluate(zero_action(space))
    out["controller"] = name
    return out


def comparison(final: dict[str, Any], base: dict[str, Any] | None) -> dict[str, Any]:
    """Trained vs base on the same plan: IAE (the evaluation's primary metric, lower is
    better) and chattering index ``ci`` (lower is smoother), each with the ratio trained / base."""
    out: dict[str, Any] = {"primary": "iae", "trained": {k: final[k] for k in ("return", "iae", "ci")}}
    if base is None:
        return out
    out["base"] = {"controller": base["controller"], **{k: base[k] for k in ("return", "iae", "ci")}}
    out["ratio"] = {k: (final[k] / base[k] if base[k] else None) for k in ("iae", "ci")}
    return out


def final_lines(meta: dict[str, Any]) -> list[str]:
    """The closing lines of ``smc-train`` (from run.json's ``final_eval`` and ``final_vs_base``)."""
    fin, cmp_ = meta.get("final_eval"), meta.get("final_vs_base")
    if not fin or not cmp_:
        return []
    n = len(fin.get("episodes") or []) or len(eval_plan_of(meta))
    lines = [f"final evaluation ({n} episodes, evaluation seeds of run.json seeds.eval_plan):"]
    t = cmp_["trained"]
    lines.append(f"  trained policy : IAE {t['iae']:.6g}  chattering {t['ci']:.6g}  return {t['return']:.6g}")
    if "base" in cmp_:
        b, r = cmp_["base"], cmp_["ratio"]
        lines.append(f"  base {b['controller']:<9} : IAE {b['iae']:.6g}  chattering {b['ci']:.6g}  return {b['return']:.6g}")

        def fmt(x: float | None) -> str:
            return "n/a" if x is None else f"{x:.4g}"

        lines.append(f"  ratio trained/base: IAE {fmt(r['iae'])}  chattering {fmt(r['ci'])}  (< 1: better than the base)")
    else:
        lines.append("  (no base SMC for this env id: nothing to compare with)")
    if meta.get("fps") is not None:
        lines.append(f"  training throughput: {meta['fps']:,.0f} agent steps/s (fps in run.json)")
    return lines


def eval_plan_of(meta: dict[str, Any]) -> list:
    return list(((meta.get("seeds") or {}).get("eval_plan")) or [])


SELECT_BY = ("return", "log_iae")


def selection_score(rec: dict[str, Any], select_by: str = "return") -> float:
    """Higher is better: the mean evaluation return, or (``log_iae``) minus the mean log IAE."""
    if select_by == "return":
        return float(rec["return"])
    if select_by == "log_iae":
        return -float(rec["mean_log_iae"]) if "mean_log_iae" in rec else -np.inf
    raise ConfigError(f"select_by must be one of {list(SELECT_BY)}, got {select_by!r}")

