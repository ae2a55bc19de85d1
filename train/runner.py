"""Library code of ``smc-train``: build envs, model, callbacks and the run folder; train; resume.

Protocol (documented for the leaderboard, whose held-out seeds are >= 1000):

* training episodes are reset with seeds drawn from ``train_seed_range`` = range(0, 900) by
  default (each sub-env has its own seed generator, seeded from the run seed and its rank,
  its state saved in checkpoints); with several ``train_scenarios`` the scenario of an episode
  is drawn from its seed;
* evaluation during training runs the deterministic policy on a FIXED list of
  (scenario, seed) pairs: ``eval_episodes`` seeds from ``eval_seeds`` = range(900, 1000),
  cycled over the ``eval_scenarios`` (default: the training scenarios), the same list at every
  evaluation; the best model by mean evaluation return (run key ``select_by: log_iae``: by
  the mean log IAE of the evaluation episodes) is kept as ``best_model.zip``.

Run folder::

    <run>/config.yml      the exact resolved config (hyperparameters + run keys)
    <run>/run.json        command line, args, seeds, versions, git commit, wall time,
                          timesteps, status, final evaluation metrics, resume records
    <run>/model.zip       the final model (SB3 zip layout)
    <run>/model.zip.json  its plain-JSON sidecar for the leaderboard (eval.checkpoints keys:
                          env id, residual base/scale/period, obs_indices, rescale_action,
                          net_arch, VecNormalize obs_mean/obs_var/clip_obs/epsilon)
    <run>/vecnormalize.npz  the final VecNormalize statistics (when normalize is on)
    <run>/best_model.zip  the best model by evaluation return (or select_by), with
                          best_model.zip.json and vecnormalize_best.npz saved at that moment
    <run>/evaluations.json  every periodic evaluation
    <run>/checkpoints/    periodic + on-signal checkpoints (train.checkpoint)
    <run>/tb/             TensorBoard logs, only when tensorboard is importable

Nothing in a run folder is unpickled when smc-train reads it back (``--resume``,
:func:`export_policy`): weights through ``torch.load(weights_only=True)``, everything else
JSON or ``.npz`` with ``allow_pickle=False`` (a run folder is untrusted input). A resumed run
continues the very same training (see :mod:`train.checkpoint`): stopped at a checkpoint and
resumed, it ends bit-identical to the uninterrupted run.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import smc_gym
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.config import dump_yaml, resolve_config, split_config
from train.validate import check_run

MULTIAGENT_IDS = ("usv_formation_v0",)

# Default randomised training scenarios per plant (used when the config names none and they exist).
TRAIN_SCENARIOS: dict[str, tuple[str, ...]] = {
    "cartpole": ("cartpole_paper_case1_train", "cartpole_paper_case2_train"),
    "qtr": ("qtr_train",),
    "hover": ("hover_train",),
    "usv": ("usv_train",),
}


# ------------------------------------------------------------------------------- wrappers
class SeedRange(gym.Wrapper):
    """Reset every episode with a seed drawn from ``range(low, high)`` (the training seeds).

    A seed given to ``reset`` (SB3 seeds the first reset of a vec env) re-seeds the seed
    generator; the generator state is exposed for checkpoints (``get_seed_state``).
    """

    def __init__(self, env: gym.Env, low: int, high: int, seed: int | None = None) -> None:
        super().__init__(env)
        if not 0 <= low < high:
            raise ConfigError(f"train_seed_range must be [low, high) with 0 <= low < high, got [{low}, {high})")
        self.low, self.high = int(low), int(high)
        self._seed_rng = np.random.default_rng(seed)
        self.last_seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
        s = int(self._seed_rng.integers(self.low, self.high))
        self.last_seed = s
        obs, info = self.env.reset(seed=s, options=options)
        info["episode_seed"] = s
        return obs, info

    def get_seed_state(self) -> dict:
        return self._seed_rng.bit_generator.state

    def set_seed_state(self, state: dict) -> None:
        self._seed_rng.bit_generator.state = state


class ScenarioMixture(gym.Env):
    """Several envs (same spaces, different scenarios); each episode runs one, drawn from its seed."""

    def __init__(self, envs: list[gym.Env]) -> None:
        self.envs = envs
        self.observation_space = envs[0].observation_space
        self.action_space = envs[0].action_space
        for e in envs[1:]:
            if e.observation_space != self.observation_space or e.action_space != self.action_space:
                raise ConfigError("ScenarioMixture: all scenarios must have the same spaces")
        self.metadata = envs[0].metadata
        self._cur = envs[0]
        self.index = 0

    @property
    def unwrapped(self):  # the current scenario's base env (dt, nominal, plant)
        return self._cur.unwrapped

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.index = int(np.random.default_rng([int(seed), 7]).integers(len(self.envs)))
        else:
            self.index = int(self.np_random.integers(len(self.envs)))
        self._cur = self.envs[self.index]
        obs, info = self._cur.reset(seed=seed, options=options)
        info["scenario_index"] = self.index
        return obs, info

    def step(self, action):
        return self._cur.step(action)

    def close(self) -> None:
        for e in self.envs:
            e.close()


class ChatterPenalty(gym.Wrapper):
    """Training reward minus ``coef * sum_i |u_k - u_(k-1)|_i / u_high_i`` (the applied control
    of ``info["control"]``; with an agent period > 1 the controls compared are the last ones of
    successive agent steps)."""

    def __init__(self, env: gym.Env, coef: float) -> None:
        super().__init__(env)
        self.coef = float(coef)
        high = np.asarray(env.unwrapped.action_space.high, dtype=np.float64)
        self._high = np.where(np.isfinite(high) & (high > 0), high, 1.0)
        self._u_prev: np.ndarray | None = None

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._u_prev = None
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        u = np.asarray(info.get("control", 0.0), dtype=np.float64)
        if self._u_prev is not None:
            r = float(r) - self.coef * float(np.sum(np.abs(u - self._u_prev) / self._high))
        self._u_prev = u
        return obs, r, term, trunc, info


class ObsSelect(gym.ObservationWrapper):
    """Keep only the observation entries ``indices`` (e.g. drop the cart position, which runs
    away unboundedly and does not enter the pole's dynamics)."""

    def __init__(self, env: gym.Env, indices: list[int]) -> None:
        super().__init__(env)
        self.indices = np.asarray(indices, dtype=np.int64)
        n = env.observation_space.shape[0]
        if self.indices.size == 0 or self.indices.min() < -n or self.indices.max() >= n:
            raise ConfigError(f"obs_indices {indices!r} out of range for an observation of size {n}")
        box = env.observation_space
        self.observation_space = gym.spaces.Box(box.low[self.indices], box.high[self.indices], dtype=box.dtype)

    def observation(self, obs):
        return np.asarray(obs)[self.indices]


class AbsErrorPenalty(gym.Wrapper):
    """Training reward minus ``coef * (t_(k+1) - t_k) * sum_i |e_i| / e_scale`` on the tracked
    states (``position_index``): aligns the training reward with the IAE metric."""

    def __init__(self, env: gym.Env, coef: float, e_scale: float) -> None:
        super().__init__(env)
        self.coef, self.e_scale = float(coef), float(e_scale)
        self._pos = list(getattr(env.unwrapped, "position_index", ()) or ())
        self._t = 0.0

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self._t = float(info.get("t", 0.0))
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if self._pos:
            e = np.asarray(info["state"])[self._pos] - np.asarray(info["reference"]).reshape(-1)[: len(self._pos)]
            r = float(r) - self.coef * (float(info["t"]) - self._t) * float(np.sum(np.abs(e))) / self.e_scale
        self._t = float(info["t"])
        return obs, r, term, trunc, info


class ActionPenalty(gym.Wrapper):
    """Training reward minus ``coef * dt_agent * mean(a^2)`` of the agent's own action in
    [-1, 1]: for a residual, a pull towards zero (the base alone) wherever the correction
    does not pay, e.g. in the steady state the SMC already handles."""

    def __init__(self, env: gym.Env, coef: float) -> None:
        super().__init__(env)
        self.coef = float(coef)
        base = env.unwrapped
        self._dt = float(getattr(base, "dt", 1.0)) * int(getattr(env, "agent_period", 1) or 1)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return obs, float(r) - self.coef * self._dt * float(np.mean(a * a)), term, trunc, info


class TerminationPenalty(gym.Wrapper):
    """Training reward minus ``penalty`` when an episode terminates (fallen, diverged): with
    negative per-step rewards, ending the episode early would otherwise pay."""

    def __init__(self, env: gym.Env, penalty: float) -> None:
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        if term:
            r = float(r) - self.penalty
        return obs, r, term, trunc, info


# ----------------------------------------------------------------------------- env factory
def plant_of(env_id: str) -> str:
    if env_id in MULTIAGENT_IDS:
        return "usv"
    if env_id in smc_gym.RESIDUAL_ENVS:
        env_id = smc_gym.RESIDUAL_ENVS[env_id][0]
    entry = smc_gym.ENVS.get(env_id)
    if entry is None:
        return ""
    mod = entry[0].split(":")[0].rsplit(".", 1)[-1]
    return {"usv_single": "usv"}.get(mod, mod)


def resolve_env(env_id: str, base: str | None) -> dict[str, Any]:
    """What to build for ``--env`` (and ``--base``): residual, pure RL, or multi-agent residual."""
    if env_id in MULTIAGENT_IDS:
        from train.multiagent import USV_SCALE

        return {"kind": "multiagent", "env_id": env_id, "base": base or "usv/asofntsmc",
                "scale": list(USV_SCALE), "agent_period": 1}
    if env_id in smc_gym.RESIDUAL_ENVS:
        base_id, default_base, scale, period = smc_gym.RESIDUAL_ENVS[env_id]
        return {"kind": "residual", "env_id": env_id, "base_id": base_id, "base": base or default_base,
                "scale": list(scale), "agent_period": int(period)}
    if env_id not in gym.registry:
        raise ConfigError(
            f"unknown env id {env_id!r}; residual ids: {sorted(smc_gym.RESIDUAL_ENVS)}, plain ids: "
            f"{sorted(smc_gym.ENVS)}, multi-agent: {list(MULTIAGENT_IDS)}"
        )
    if base is not None:
        # a plain id with --base: residual training on that id with its residual id's scale/period
        for rid, (base_id, _b, scale, period) in smc_gym.RESIDUAL_ENVS.items():
            if base_id == env_id:
                return {"kind": "residual", "env_id": rid, "base_id": base_id, "base": base,
                        "scale": list(scale), "agent_period": int(period)}
        raise ConfigError(f"--base needs a residual-capable env; {env_id!r} has no residual id")
    return {"kind": "rl", "env_id": env_id}


def default_train_scenarios(plant: str) -> list[str] | None:
    from smc_gym.scenarios import list_scenarios

    try:
        have = set(list_scenarios(plant))
    except ModuleNotFoundError:
        return None
    names = [s for s in TRAIN_SCENARIOS.get(plant, ()) if s in have]
    return names or None


def make_single_env(spec: dict[str, Any], scenario: str | None, run: dict[str, Any], training: bool) -> gym.Env:
    """One env of the run (no seed/monitor wrappers): the residual or plain id with its scenario."""
    kw = dict(run.get("env_kwargs") or {})
    if scenario is not None:
        kw["scenario"] = scenario
    if spec["kind"] == "residual":
        env = gym.make(spec["env_id"], base=spec["base"], base_action_in_obs=bool(run.get("base_action_in_obs", True)), **kw)
    else:
        env = gym.make(spec["env_id"], **kw)
        if run.get("rescale_action", True) and isinstance(env.action_space, gym.spaces.Box):
            env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
    if training and float(run.get("chatter_coef") or 0.0) > 0:
        env = ChatterPenalty(env, float(run["chatter_coef"]))
    if training and float(run.get("abs_error_coef") or 0.0) > 0:
        env = AbsErrorPenalty(env, float(run["abs_error_coef"]), float(run.get("abs_error_scale") or 1.0))
    if training and float(run.get("action_coef") or 0.0) > 0:
        env = ActionPenalty(env, float(run["action_coef"]))
    if training and float(run.get("termination_penalty") or 0.0) > 0:
        env = TerminationPenalty(env, float(run["termination_penalty"]))
    if run.get("obs_indices") is not None:
        env = ObsSelect(env, list(run["obs_indices"]))
    return env


def _ignore_signals() -> None:
    """Sub-process workers leave SIGINT/SIGTERM to the trainer (which checkpoints, then closes them)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def train_mixture(run: dict[str, Any]) -> list[tuple[str | None, dict[str, Any]]]:
    """(scenario, run config) of every member of the training mixture: each of
    ``train_scenarios`` crossed with each of ``train_variants`` (env-kwarg overrides merged over
    ``env_kwargs``, e.g. ``{inertia_scale: 0.82}``), so training covers settings a scenario's own
    randomisation does not reach. One member is drawn per episode (from its seed)."""
    scen = run.get("train_scenarios") or [None]
    variants = run.get("train_variants") or [None]
    if not isinstance(variants, list) or not all(v is None or isinstance(v, dict) for v in variants):
        raise ConfigError(f"train_variants must be a list of env-kwarg mappings, got {variants!r}")
    out = []
    for s in scen:
        for v in variants:
            out.append((s, run if not v else dict(run, env_kwargs={**(run.get("env_kwargs") or {}), **v})))
    return out


def train_env_fn(spec: dict[str, Any], run: dict[str, Any], rank: int, seed: int, in_subprocess: bool) -> Callable[[], gym.Env]:
    def _make() -> gym.Env:
        if in_subprocess:
            _ignore_signals()
            import torch

            torch.set_num_threads(1)
        from stable_baselines3.common.monitor import Monitor

        import smc_gym  # noqa: F401 - registers the ids in a fresh worker

        envs = [make_single_env(spec, s, r, training=True) for s, r in train_mixture(run)]
        env = envs[0] if len(envs) == 1 else ScenarioMixture(envs)
        lo, hi = run.get("train_seed_range") or (0, 900)
        env = SeedRange(env, int(lo), int(hi), seed=np.random.SeedSequence([seed, rank]).generate_state(1)[0])
        # outermost: records the episode so that a checkpoint can put the env back mid-episode
        return ck.EpisodeRecorder(Monitor(env))

    return _make


def eval_plan(run: dict[str, Any]) -> list[tuple[str | None, int]]:
    """The fixed (scenario, seed) list of the periodic evaluation."""
    scen = run.get("eval_scenarios") or run.get("train_scenarios") or [None]
    lo, hi = run.get("eval_seeds") or (900, 1000)
    seeds = list(range(int(lo), int(hi)))[: int(run.get("eval_episodes") or 10)]
    return [(scen[i % len(scen)], s) for i, s in enumerate(seeds)]


def episode_metrics(env: gym.Env, predict: Callable[[np.ndarray], np.ndarray], seed: int) -> dict[str, float]:
    """Return (env reward), IAE of the tracked states, chattering index of the applied control."""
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
            iae += float(np.sum(np.abs(e))) * (float(info["t"]) - t_end)
        t_end = float(info["t"])
        u = np.asarray(info["control"], dtype=np.float64)
        if u_prev is not None:
            tv += float(np.sum(np.abs(u - u_prev)))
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

    def __init__(self, spec: dict[str, Any], run: dict[str, Any]) -> None:
        self.plan = eval_plan(run)
        self.envs: dict[Any, gym.Env] = {}
        erun = dict(run)
        if run.get("eval_env_kwargs"):
            erun["env_kwargs"] = {**(run.get("env_kwargs") or {}), **run["eval_env_kwargs"]}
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


BEST_VECNORMALIZE = "vecnormalize_best.npz"
FINAL_VECNORMALIZE = "vecnormalize.npz"


def vecnormalize_file(model_file: str) -> str:
    """The VecNormalize statistics that belong to ``model_file`` of a run folder:
    ``best_model.zip`` -> ``vecnormalize_best.npz`` (saved with it at the new best),
    ``model.zip`` -> ``vecnormalize.npz`` (saved at the end). Plain ``.npz`` arrays
    (``obs_mean``, ``obs_var``, ``obs_count``, ``ret_*``, ``clip_obs``, ``epsilon``), read with
    ``allow_pickle=False``; a checkpoint keeps its own in ``arrays.npz``."""
    p = Path(model_file)
    return str(p.parent / (BEST_VECNORMALIZE if p.name == "best_model.zip" else FINAL_VECNORMALIZE))


def save_vecnormalize(model: Any, path: Path) -> bool:
    """The model's VecNormalize statistics as ``.npz`` (atomically) if it has one; True if written."""
    vn = ck._vecnormalize(model.get_env()) if model.get_env() is not None else None
    if vn is None:
        return False
    ck.atomic_write_npz(path, ck.vecnormalize_arrays(vn))
    return True


def read_vecnormalize(path: Path) -> dict[str, Any]:
    """``{mean, var, epsilon, clip_obs}`` of a run's statistics file (no pickle is read)."""
    a = ck.read_npz(path)
    try:
        return {"mean": a["obs_mean"].astype(np.float64).tolist(), "var": a["obs_var"].astype(np.float64).tolist(),
                "epsilon": float(a["epsilon"]), "clip_obs": float(a["clip_obs"])}
    except KeyError as exc:
        raise ck.UnsafeRunFileError(f"{path}: no {exc} array (not a statistics file of smc-train)") from exc


def sidecar(spec: dict[str, Any], cfg: dict[str, Any], algo: str, norm: dict[str, Any] | None) -> dict[str, Any] | None:
    """The plain-JSON ``<zip>.json`` the leaderboard reads (:mod:`eval.checkpoints`): how the
    model acts (env id, residual base/scale/period, observation selection, action rescaling)
    and the observation statistics that belong to it. None for the multi-agent route (its
    parameter-shared observation is not a single-env checkpoint's)."""
    if spec["kind"] == "multiagent":
        return None
    pk = dict(cfg.get("policy_kwargs") or {})
    d: dict[str, Any] = {"env_id": spec["env_id"], "residual": spec["kind"] == "residual", "algo": algo.upper()}
    if pk.get("net_arch") is not None:
        d["net_arch"] = pk["net_arch"]
    if isinstance(pk.get("activation_fn"), str):
        d["activation_fn"] = pk["activation_fn"].lower()
    if spec["kind"] == "residual":
        d.update(base=spec["base"], scale=[float(x) for x in spec["scale"]], agent_period=int(spec["agent_period"]),
                 base_action_in_obs=bool(cfg.get("base_action_in_obs", True)))
    else:
        d["rescale_action"] = bool(cfg.get("rescale_action", True))
    if cfg.get("obs_indices") is not None:
        d["obs_indices"] = [int(i) for i in cfg["obs_indices"]]
    if norm is not None:
        d.update(obs_mean=norm["mean"], obs_var=norm["var"], clip_obs=norm["clip_obs"], epsilon=norm["epsilon"])
    return d


def save_model_files(model: Any, run_dir: Path, name: str, spec: dict[str, Any], cfg: dict[str, Any], algo: str) -> None:
    """``<name>`` (SB3 zip) with its statistics (``.npz``) and its sidecar ``<name>.json``:
    statistics and sidecar are written first, so a new zip never pairs with older statistics."""
    stats = run_dir / vecnormalize_file(name)
    norm = None
    if save_vecnormalize(model, stats):
        vn = ck._vecnormalize(model.get_env())
        norm = {"mean": vn.obs_rms.mean.tolist(), "var": vn.obs_rms.var.tolist(),
                "epsilon": float(vn.epsilon), "clip_obs": float(vn.clip_obs)}
    side = sidecar(spec, cfg, algo, norm)
    if side is not None:
        ck.atomic_write_json(run_dir / (name + ".json"), side)
    ck.atomic_write_path(run_dir / name, model.save)


def make_wall_limit_callback(limit_s: float | None, elapsed: Callable[[], float]):
    """SB3 callback ending training (as done, not interrupted) once the run's wall time, over
    all its segments, exceeds ``limit_s`` (run key ``max_wall_time_s``; None: no limit)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _WallLimit(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.hit = False

        def _on_step(self) -> bool:
            if limit_s is not None and elapsed() > float(limit_s):
                self.hit = True
                return False
            return True

    return _WallLimit()


SELECT_BY = ("return", "log_iae")


def selection_score(rec: dict[str, Any], select_by: str = "return") -> float:
    """Higher is better: the mean evaluation return, or (``log_iae``) minus the mean log IAE."""
    if select_by == "return":
        return float(rec["return"])
    if select_by == "log_iae":
        return -float(rec["mean_log_iae"]) if "mean_log_iae" in rec else -np.inf
    raise ConfigError(f"select_by must be one of {list(SELECT_BY)}, got {select_by!r}")


def make_eval_callback(run_dir: Path, evaluator: Evaluator, every: int, stopper: ck.GracefulExit,
                       select_by: str = "return", restore: dict[str, Any] | None = None,
                       save_best: Callable[[Any], None] | None = None):
    """Periodic evaluation (at rollout ends, every ``every`` timesteps) and ``best_model.zip``.

    ``restore`` is the callback's state saved in the checkpoint resumed from (``get_state``:
    evaluations done, best score, step of the last evaluation): the history in
    evaluations.json is cut back to the checkpoint's and the schedule continues as if never
    interrupted. Without it (a new run) the history starts empty."""
    from stable_baselines3.common.callbacks import BaseCallback

    if select_by not in SELECT_BY:  # fail before training, not at the first evaluation
        raise ConfigError(f"select_by must be one of {list(SELECT_BY)}, got {select_by!r}")

    class _Eval(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last = 0
            self.history: list[dict[str, Any]] = []
            self.best = -np.inf
            self.restored = restore is not None
            if restore is not None:
                path = run_dir / "evaluations.json"
                hist = ck.read_json(path) if path.exists() else []
                if not isinstance(hist, list):
                    raise ck.UnsafeRunFileError(f"{path}: not a JSON list of evaluations")
                self.history = hist[: int(restore.get("n_evals", 0))]
                self.best = -np.inf if restore.get("best") is None else float(restore["best"])
                self.last = int(restore.get("last", 0))

        def get_state(self) -> dict[str, Any]:
            return {"n_evals": len(self.history), "best": None if not np.isfinite(self.best) else float(self.best),
                    "last": int(self.last)}

        def _on_training_start(self) -> None:
            if not self.restored:
                self.last = self.num_timesteps
            if every and self.num_timesteps == 0 and not self.history:
                # the starting point (e.g. a warm start) is a candidate for best_model too
                self._evaluate()

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            # also after a signal: the stop comes at the next rollout start, and a resumed
            # run must find this evaluation done, as an uninterrupted one would
            if not every or self.num_timesteps - self.last < every:
                return
            self.last = self.num_timesteps
            self._evaluate()

        def _evaluate(self) -> None:
            res = evaluator(self.model)
            rec = {k: v for k, v in res.items() if k != "episodes"}
            rec["timesteps"] = int(self.num_timesteps)
            self.history.append(rec)
            ck.atomic_write_json(run_dir / "evaluations.json", self.history)
            self.logger.record("eval/mean_return", rec["return"])
            self.logger.record("eval/mean_iae", rec["iae"])
            self.logger.record("eval/mean_ci", rec["ci"])
            score = selection_score(rec, select_by)
            if score > self.best:
                self.best = score
                # the observation statistics the best model was evaluated (and trained) with,
                # in its .npz and its sidecar: written first, so a best_model.zip never pairs
                # with older statistics
                if save_best is not None:
                    save_best(self.model)
                else:
                    save_vecnormalize(self.model, run_dir / BEST_VECNORMALIZE)
                    ck.atomic_write_path(run_dir / "best_model.zip", self.model.save)

    return _Eval()


# --------------------------------------------------------------------------- model, vec env
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}


def _algo_cls(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]


def policy_kwargs(pk: dict[str, Any] | None) -> dict[str, Any]:
    import torch

    pk = dict(pk or {})
    act = pk.get("activation_fn")
    if isinstance(act, str):
        name = ACTIVATIONS.get(act.lower())
        if name is None:
            raise ConfigError(f"policy_kwargs.activation_fn {act!r} unknown; allowed: {sorted(ACTIVATIONS)}")
        pk["activation_fn"] = getattr(torch.nn, name)
    return pk


def build_vec_env(spec: dict[str, Any], run: dict[str, Any], seed: int, n_envs: int, vec: str):
    if spec["kind"] == "multiagent":
        from train.multiagent import make_multiagent_vec_env

        return make_multiagent_vec_env(spec, run, seed, n_envs, vec)
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    sub = vec == "subproc" and n_envs > 1
    fns = [train_env_fn(spec, run, i, seed, in_subprocess=sub) for i in range(n_envs)]
    if sub:
        return SubprocVecEnv(fns, start_method="forkserver")
    if vec not in ("dummy", "subproc"):
        raise ConfigError(f"--vec must be 'dummy' or 'subproc', got {vec!r}")
    return DummyVecEnv(fns)


def wrap_normalize(venv, run: dict[str, Any], gamma: float):
    norm = run.get("normalize")
    if not norm:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    kw = norm if isinstance(norm, dict) else {}
    return VecNormalize(venv, gamma=gamma, **kw)


def build_model(algo: str, algo_kw: dict[str, Any], run: dict[str, Any], venv, seed: int, tb: str | None):
    kw = dict(algo_kw)
    kw["policy_kwargs"] = policy_kwargs(kw.get("policy_kwargs"))
    if algo == "td3" and run.get("noise_type") == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        m = venv.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(m), float(run.get("noise_std", 0.1)) * np.ones(m))
    for k in ("learning_rate", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm", "tau"):
        if isinstance(kw.get(k), str):
            try:
                kw[k] = float(kw[k])
            except ValueError:
                pass
    return _algo_cls(algo)(run.get("policy", "MlpPolicy"), venv, seed=seed, verbose=0, device="cpu", tensorboard_log=tb, **kw)


def _warm_start(model: Any, venv, ws: dict[str, Any], spec: dict[str, Any], seed: int) -> dict[str, Any]:
    """Behaviour-clone the run's ``warm_start`` expert into ``model`` (see :mod:`train.warmstart`)."""
    from train.warmstart import warm_start

    scale = ws.get("scale", spec.get("scale")) if isinstance(ws, dict) else None
    if scale is None:
        raise ConfigError("warm_start needs the residual scale: train a residual id, or give warm_start.scale")
    return warm_start(model, venv, ws, scale, seed)


# ------------------------------------------------------------------------------ metadata
def git_info() -> dict[str, Any]:
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    return {"commit": commit or None, "dirty": dirty}


def versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {"smc_gym": smc_gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gym.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def default_run_dir(env_id: str, algo: str, seed: int, root: str = "runs") -> Path:
    slug = env_id.replace("smc_gym/", "").replace("/", "_")
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{slug}-{algo}-s{seed}-{stamp}"


# ------------------------------------------------------------------------------- training
def train(args: dict[str, Any], argv: list[str] | None = None) -> tuple[Path, int]:
    """A new run from CLI-style ``args`` (see :class:`train.cli.TrainArgs`); returns (run dir, exit code)."""
    spec = resolve_env(args["env"], args.get("base"))
    cfg = resolve_config(spec["env_id"] if spec["kind"] != "multiagent" else args["env"], args["algo"],
                         args.get("config"), args.get("set"))
    run, _ = split_config(cfg)
    if args.get("timesteps") is not None:
        cfg["n_timesteps"] = int(args["timesteps"])
    if args.get("n_envs") is not None:
        cfg["n_envs"] = int(args["n_envs"])
    if not cfg.get("train_scenarios"):
        cfg["train_scenarios"] = default_train_scenarios(plant_of(spec["env_id"]))
    check_run(args, spec, cfg)  # flags, hyperparameters, run keys, envs: refused before the run folder exists
    run_dir = Path(args["out"]) if args.get("out") else default_run_dir(args["env"], args["algo"], int(args["seed"]))
    if (run_dir / "run.json").exists():
        raise ConfigError(f"{run_dir} already holds a run; continue it with `smc-train --resume {run_dir}`")
    run_dir.mkdir(parents=True, exist_ok=True)
    dump_yaml(cfg, run_dir / "config.yml")
    meta = {
        "command": " ".join(argv if argv is not None else sys.argv),
        "argv": list(argv if argv is not None else sys.argv[1:]),
        "args": args,
        "spec": spec,
        "env_id": args["env"],
        "algo": args["algo"],
        "seed": int(args["seed"]),
        "seeds": {"train_seed_range": cfg.get("train_seed_range"), "eval_plan": eval_plan(cfg),
                  "note": "training episode seeds are drawn from train_seed_range only; "
                          "leaderboard held-out seeds (>= 1000) are disjoint"},
        "package_version": smc_gym.__version__,
        "versions": versions(),
        "git": git_info(),
        "host": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "started": _now(),
        "status": "running",
        "target_timesteps": int(cfg["n_timesteps"]),
        "timesteps": 0,
        "wall_time_s": 0.0,
        "segments": [],
        "resumes": [],
    }
    ck.atomic_write_json(run_dir / "run.json", meta)
    return run_dir, _run_segment(run_dir, meta, cfg, args, resume=False)


# flags --resume may change: they do not change what is trained (``timesteps`` sets a new total)
RESUME_MAY_CHANGE = ("progress", "vec", "threads", "timesteps")


def _same_flag(key: str, recorded: Any, given: Any) -> bool:
    if key == "out" and recorded is not None and given is not None:
        return Path(str(recorded)).resolve() == Path(str(given)).resolve()
    if isinstance(recorded, (list, tuple)) or isinstance(given, (list, tuple)):
        return list(recorded or []) == list(given or [])
    return recorded == given


def _read_run(run_dir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    import yaml

    try:
        meta = ck.read_json(run_dir / "run.json")
        cfg = yaml.safe_load((run_dir / "config.yml").read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{run_dir} is not a run folder (no run.json/config.yml)") from exc
    except yaml.YAMLError as exc:
        raise ck.UnsafeRunFileError(f"{run_dir / 'config.yml'}: not plain YAML: {exc}") from exc
    if not isinstance(meta, dict) or not isinstance(cfg, dict) or not isinstance(meta.get("spec"), dict):
        raise ck.UnsafeRunFileError(f"{run_dir}: run.json/config.yml are not smc-train's mappings")
    return meta, cfg


def resume(run_dir: str | Path, argv: list[str] | None = None, overrides: dict[str, Any] | None = None) -> tuple[Path, int]:
    """Continue ``run_dir`` from its last checkpoint until its requested total timesteps.

    ``overrides`` are the flags given with ``--resume`` (only those given): ``progress``,
    ``vec``, ``threads`` and ``timesteps`` (a new total) may change; any other flag must equal
    the run's recorded value (accepted then), a conflicting one is refused. A run with no
    complete checkpoint (it crashed before its first) is started afresh from its recorded
    config, saying so on stderr."""
    run_dir = Path(run_dir)
    meta, cfg = _read_run(run_dir)
    args = dict(meta["args"])
    overrides = {k: v for k, v in dict(overrides or {}).items() if k != "resume" and v is not None}
    conflicts = [(k, args.get(k), v) for k, v in overrides.items()
                 if k not in RESUME_MAY_CHANGE and not _same_flag(k, args.get(k), v)]
    if conflicts:
        said = "; ".join(f"--{k.replace('_', '-')} {v!r} (recorded: {old!r})" for k, old, v in conflicts)
        raise ConfigError(f"{run_dir}: --resume continues the run as it was started; these flags conflict with its "
                          f"recorded values: {said}. Drop them (only --timesteps, --vec, --threads, --no-progress may "
                          f"change), or start a new run with another --out")
    new_total = overrides.pop("timesteps", None)
    args.update({k: v for k, v in overrides.items() if k in RESUME_MAY_CHANGE})
    rec = {"at": _now(), "command": " ".join(argv if argv is not None else sys.argv),
           "from_checkpoint": None, "from_timesteps": None}
    if new_total is not None and int(new_total) != int(cfg["n_timesteps"]):
        # extend (or shorten) the run: the new total is recorded in config.yml and here
        rec["target_timesteps"] = {"old": int(cfg["n_timesteps"]), "new": int(new_total)}
        cfg["n_timesteps"] = int(new_total)
        meta["target_timesteps"] = int(new_total)
        dump_yaml(cfg, run_dir / "config.yml")
    meta["resumes"].append(rec)
    return run_dir, _run_segment(run_dir, meta, cfg, args, resume=True)


def _run_segment(run_dir: Path, meta: dict[str, Any], cfg: dict[str, Any], args: dict[str, Any], resume: bool) -> int:
    import torch

    torch.set_num_threads(int(args.get("threads") or 1))
    t0 = time.time()
    stopper = ck.GracefulExit().install()
    spec = meta["spec"]
    algo = meta["algo"]
    seed = int(meta["seed"])
    run, algo_kw = split_config(cfg)
    n_envs = int(cfg.get("n_envs") or 1)
    venv = build_vec_env(spec, run, seed, n_envs, args.get("vec") or "dummy")
    tb = str(run_dir / "tb") if tensorboard_available() else None
    state: dict[str, Any] = {}
    try:
        venv = wrap_normalize(venv, run, float(algo_kw.get("gamma", 0.99)))
        # the model is always built from the run's config, as a new run builds it; a
        # checkpoint then only brings back its tensors and plain data (nothing unpickled)
        model = build_model(algo, algo_kw, run, venv, seed, tb)
        ckpt = ck.latest_checkpoint(run_dir) if resume else None
        if resume and ckpt is None:
            print(f"smc-train: {run_dir} has no complete checkpoint (it stopped before its first one): "
                  f"starting it afresh from its recorded config", file=sys.stderr)
            meta["resumes"][-1].update(restarted_fresh=True, from_timesteps=0)
            for stale in ("evaluations.json", "best_model.zip", "best_model.zip.json", BEST_VECNORMALIZE):
                (run_dir / stale).unlink(missing_ok=True)
            resume = False
        if resume:
            state = ck.load_checkpoint(model, ckpt, venv)
            meta["resumes"][-1].update(from_checkpoint=ckpt.name, from_timesteps=int(model.num_timesteps))
            # wall time up to the checkpoint (a SIGKILLed segment never wrote its own record)
            meta["wall_time_s"] = float(state.get("wall_time_s", meta.get("wall_time_s", 0.0)))
        elif run.get("warm_start"):
            meta["warm_start"] = _warm_start(model, venv, run["warm_start"], spec, seed)
            # a run interrupted from here resumes from the warm-started weights
            ck.save_checkpoint(model, run_dir, {"wall_time_s": time.time() - t0, "eval": None})
        ck.atomic_write_json(run_dir / "run.json", meta)
        target = int(cfg["n_timesteps"])
        if spec["kind"] == "multiagent":
            from train.multiagent import MultiAgentEvaluator

            evaluator = MultiAgentEvaluator(spec, run)
        else:
            evaluator = Evaluator(spec, run)
        elapsed_before = float(meta.get("wall_time_s", 0.0))
        from stable_baselines3.common.callbacks import CallbackList

        eval_cb = make_eval_callback(run_dir, evaluator, int(args.get("eval_freq") or 0), stopper,
                                     select_by=str(run.get("select_by") or "return"), restore=state.get("eval"),
                                     save_best=lambda m: save_model_files(m, run_dir, "best_model.zip", spec, cfg, algo))

        def extra() -> dict[str, Any]:
            return {"wall_time_s": elapsed_before + time.time() - t0, "eval": eval_cb.get_state()}

        wall_cb = make_wall_limit_callback(run.get("max_wall_time_s"), lambda: elapsed_before + time.time() - t0)
        noise = state.get("action_noise")
        cbs = CallbackList([
            ck.make_callbacks(run_dir, int(args.get("checkpoint_freq") or 0), stopper, extra,
                              on_training_start=lambda m: ck.restore_action_noise(m, noise)),
            eval_cb,
            wall_cb,
        ])
        remaining = target - int(model.num_timesteps)
        start_steps = int(model.num_timesteps)
        stopped_at: Path | None = None
        if remaining > 0 and not stopper.requested:
            try:
                model.learn(remaining, callback=cbs, reset_num_timesteps=not resume,
                            progress_bar=bool(args.get("progress", True)), tb_log_name="run")
            except ck.StopAtBoundary as stop:  # a signal: checkpoint saved at the rollout boundary
                stopped_at = stop.checkpoint
        if wall_cb.hit:
            meta["stopped_at_wall_limit"] = {"max_wall_time_s": float(run["max_wall_time_s"]),
                                             "timesteps": int(model.num_timesteps)}
        seg = {"start_timesteps": start_steps, "end_timesteps": int(model.num_timesteps),
               "wall_time_s": time.time() - t0, "started": _dt.datetime.fromtimestamp(t0, _dt.timezone.utc).isoformat(timespec="seconds")}
        finished = int(model.num_timesteps) >= target or wall_cb.hit
        if stopped_at is not None or (stopper.requested and not finished):
            ckpt = stopped_at or ck.save_checkpoint(model, run_dir, extra())
            meta["status"] = "interrupted"
            seg["stopped_by_signal"] = int(stopper.signum)
            seg["checkpoint"] = ckpt.name
            code = stopper.exit_code
        else:
            ck.save_checkpoint(model, run_dir, extra())
            save_model_files(model, run_dir, "model.zip", spec, cfg, algo)
            final = evaluator(model)
            meta["final_eval"] = final
            meta["status"] = "done"
            code = 0
        seg["steps_per_s"] = (seg["end_timesteps"] - start_steps) / max(seg["wall_time_s"], 1e-9)
        meta["segments"].append(seg)
        meta["timesteps"] = int(model.num_timesteps)
        meta["wall_time_s"] = elapsed_before + seg["wall_time_s"]
        meta["finished"] = _now()
        ck.atomic_write_json(run_dir / "run.json", meta)
        return code
    finally:
        stopper.restore()
        venv.close()


# ------------------------------------------------------------------------------ shipping
def _policy_class(algo: str):
    if algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    return TD3Policy


def export_policy(run_dir: str | Path, dest: str | Path, model_file: str = "model.zip", plant: str | None = None) -> Path:
    """Write a shipped-policy folder (see :mod:`agents.learned`) from a finished run.

    ``policy.pth`` holds the policy's state_dict only (tensors, loadable with
    ``torch.load(weights_only=True)``); ``policy.json`` the plain description needed to
    rebuild it; ``run.json``/``config.yml`` are copied from the run. Reads only safe formats:
    the zip's ``policy.pth`` through ``torch.load(weights_only=True)`` into a policy built
    fresh (strict), ``num_timesteps`` as plain JSON, the statistics from ``.npz``.
    """
    import hashlib
    import shutil

    import torch

    run_dir, dest = Path(run_dir), Path(dest)
    meta, cfg = _read_run(run_dir)
    spec, algo = meta["spec"], meta["algo"]
    if algo not in ("ppo", "sac", "td3"):
        raise ck.UnsafeRunFileError(f"{run_dir / 'run.json'}: unknown algo {algo!r}")
    zpath = run_dir / model_file
    params, _ = ck.read_zip_tensors(zpath)
    if spec["kind"] == "multiagent":
        from train.multiagent import make_residual_parallel

        par = make_residual_parallel(spec, cfg, (cfg.get("train_scenarios") or [None])[0], training=False)
        a0 = par.possible_agents[0]
        obs_dim, act_dim = int(par.observation_space(a0).shape[0]), int(par.action_space(a0).shape[0])
    else:
        env = make_single_env(spec, (cfg.get("train_scenarios") or [None])[0], cfg, training=False)
        obs_dim, act_dim = int(env.observation_space.shape[0]), int(env.action_space.shape[0])
        env.close()
    pk = dict(cfg.get("policy_kwargs") or {})
    for k in ("use_sde",):
        if k in cfg:
            pk[k] = cfg[k]
    if algo == "ppo" and cfg.get("use_sde"):
        pk.setdefault("full_std", True)
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
    act_space = gym.spaces.Box(-1.0, 1.0, shape=(act_dim,), dtype=np.float32)
    pol = _policy_class(algo)(obs_space, act_space, lambda _: 0.0, **policy_kwargs(pk))
    try:
        pol.load_state_dict(params["policy"], strict=True)
    except RuntimeError as exc:
        raise ck.UnsafeRunFileError(f"{zpath}: its policy weights do not fit the run's config "
                                    f"({str(exc).splitlines()[0][:300]})") from exc
    desc: dict[str, Any] = {
        "format": 1,
        "plant": plant or plant_of(spec["env_id"]),
        "kind": "rl" if spec["kind"] == "rl" else "residual",
        "algo": algo,
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "policy_kwargs": pk,
        "obs_indices": cfg.get("obs_indices"),
        "obs_norm": None,
        "source_run": run_dir.name,
        "model_file": model_file,
        "timesteps": int(meta.get("timesteps", 0)),
        # the model's own count when it was saved (a best_model.zip may be the warm start: 0)
        "model_timesteps": int(ck.zip_num_timesteps(zpath) or 0),
    }
    if spec["kind"] != "rl":
        desc["residual"] = {"base": spec["base"], "scale": spec.get("scale"), "agent_period": spec.get("agent_period", 1),
                            "base_action_in_obs": bool(cfg.get("base_action_in_obs", True))}
        if spec["kind"] == "multiagent":
            desc["residual"].update({k: spec[k] for k in ("scale", "agent_period") if k in spec})
        desc["env_id"] = smc_gym.RESIDUAL_ENVS[spec["env_id"]][0] if spec["env_id"] in smc_gym.RESIDUAL_ENVS else spec["env_id"]
    else:
        desc["env_id"] = spec["env_id"]
    if cfg.get("normalize"):
        in_ckpt = (zpath.parent / ck.ARRAYS).exists() and zpath.parent.parent.name == ck.CKPT_DIR
        vn_path = zpath.parent / ck.ARRAYS if in_ckpt else run_dir / vecnormalize_file(model_file)
        if not vn_path.exists():
            raise ConfigError(f"{run_dir}: {model_file} was trained on normalised observations but "
                              f"{vn_path.name} (its statistics) is missing")
        if in_ckpt:
            a = {k[3:]: v for k, v in ck.read_npz(vn_path).items() if k.startswith("vn_")}
            desc["obs_norm"] = {"mean": a["obs_mean"].tolist(), "var": a["obs_var"].tolist(),
                                "epsilon": float(a["epsilon"]), "clip_obs": float(a["clip_obs"])}
        else:
            desc["obs_norm"] = read_vecnormalize(vn_path)
        desc["obs_norm_file"] = vn_path.name
    dest.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in pol.state_dict().items()}
    ck.atomic_write(dest / "policy.pth", lambda f: torch.save(state, f))
    desc["sha256"] = hashlib.sha256((dest / "policy.pth").read_bytes()).hexdigest()
    ck.atomic_write_json(dest / "policy.json", desc)
    slim = {k: v for k, v in meta.items() if k != "final_eval"}
    slim["final_eval"] = {k: v for k, v in (meta.get("final_eval") or {}).items() if k != "episodes"}
    ck.atomic_write_json(dest / "run.json", slim)
    shutil.copyfile(run_dir / "config.yml", dest / "config.yml")
    return dest


# ------------------------------------------------------------------ acceptance evaluation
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
# paper scenario at the corners and midpoint of the trained range of every randomised factor.
ACCEPTANCE_SETTINGS: dict[str, list[dict[str, Any]]] = {
    "cartpole": _grid("cartpole", ("uncertainty_scale", (0.0, 1.0, 1.5))),
    "qtr": _grid("qtr", ("inertia_scale", (0.82, 1.0, 1.18))),
    "hover": _grid("hover", ("inertia_scale", (0.85, 1.0, 1.15))),
    "usv": _grid("usv", None),
}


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
    keys = [(dict(st), name, int(s)) for st in settings or ACCEPTANCE_SETTINGS[plant] for name in policy_names for s in seeds]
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
    ck.atomic_write_json(folder / "eval.json", rec)
    return rec


def heldout_stats(plant: str, names: list[str], seeds: list[int], scenario_suffix: str = "_randomized") -> list[dict[str, Any]]:
    """Mean and 95 % t-interval of IAE/CI per acceptance setting on the randomised-start variant
    of each paper scenario (seeds from the evaluation range, never used in training)."""
    t975 = {5: 2.776, 10: 2.262, 20: 2.093, 30: 2.045}  # t quantiles (n - 1 dof); 1.96 otherwise
    out = []
    for st in ACCEPTANCE_SETTINGS[plant]:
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
