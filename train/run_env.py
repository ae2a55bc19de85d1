"""Rebuild the env a run folder of ``smc-train`` was trained on (``train.make_env``).

A model of a run (``<run>/model.zip``, ``best_model.zip``, a checkpoint) acts on the agent's
observation of the run's env: the residual env with its base controller (or the plain env
with ``RescaleAction`` to [-1, 1] for pure RL), ``base_action_in_obs``, and ``ObsSelect``
with the run's ``obs_indices``. :func:`make_env` builds exactly that env from what the run
recorded (``run.json``: the env spec and seed; ``config.yml``: the resolved config), with
the builders of smc-train (:mod:`train.envs`, :mod:`train.multiagent`), so that ``model.predict(obs)`` works on its observations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from smc_gym.errors import ConfigError


def run_record(run_dir: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(run.json, config.yml) of a run folder, as :func:`train.runner.train` wrote them (read by
    :func:`train.metadata.read_run`, the reader ``--resume`` uses)."""
    from train.metadata import read_run

    run_dir = Path(run_dir)
    if not (run_dir / "run.json").is_file() or not (run_dir / "config.yml").is_file():
        raise ConfigError(f"{str(run_dir)!r} is not a run folder of smc-train (no run.json/config.yml)")
    meta, cfg = read_run(run_dir)
    if not isinstance(meta, dict) or not isinstance(meta.get("spec"), dict) or not isinstance(cfg, dict):
        raise ConfigError(f"{run_dir}: run.json has no env spec (not written by smc-train?)")
    return meta, cfg


def make_env(run_dir: str | Path, training: bool = False, scenario: str | None = None,
             env_kwargs: dict[str, Any] | None = None, rank: int = 0):
    """The env of the run folder ``run_dir`` as its training saw it, without VecNormalize.

    Example (a run made by ``smc-train --env smc_gym/CartPoleResidual-v0 ... --out RUN``)::

        import train; from stable_baselines3 import PPO

        env = train.make_env(RUN)                              # the run's evaluation env
        model = PPO.load(f"{RUN}/model.zip", device="cpu")     # or best_model.zip
        action, _ = model.predict(env.reset(seed=900)[0], deterministic=True)

    ``training=False`` (default): the env of the run's periodic evaluation (the env reward, no
    reward shaping): the residual id with the run's base controller (pure RL: the plain id
    with ``RescaleAction`` to [-1, 1] unless ``rescale_action: false``), ``base_action_in_obs``
    and ``ObsSelect(obs_indices)``, over ``env_kwargs`` updated with ``eval_env_kwargs``, on
    ``scenario`` (default: the first scenario of the run's evaluation plan).

    ``training=True``: training sub-env number ``rank`` exactly as training built it: the
    mixture of ``train_scenarios`` x ``train_variants`` (one member per episode), the training
    reward terms (chatter/abs-error/action/termination penalties), ``SeedRange`` (episode seeds
    from ``train_seed_range``, its generator seeded from the run seed and ``rank``) and SB3's
    ``Monitor``. ``scenario`` is not allowed then (the mixture draws it).

    ``env_kwargs`` (optional) update the run's env kwargs (e.g. ``{"disturbance_scale": 2.0}``).

    For a multi-agent run (``usv_formation_v0``) the result is the parameter-shared
    :class:`train.multiagent.ResidualParallelEnv` (PettingZoo parallel API; each follower's
    observation is what the shared policy sees; ``training=True`` with several mixture members:
    their :class:`train.multiagent.ScenarioMixtureParallel`).

    Observation normalisation is NOT applied: when the run's config has ``normalize``, the
    model was trained on observations normalised by SB3's VecNormalize, whose statistics are in
    the run folder (``vecnormalize.npz`` for ``model.zip``, ``vecnormalize_best.npz`` for
    ``best_model.zip``: :func:`train.artifacts.vecnormalize_file`). Apply them to each
    observation with :func:`obs_normalizer`::

        norm = train.obs_normalizer(RUN, "model.zip")   # None if not normalised
        action, _ = model.predict(norm(obs) if norm else obs, deterministic=True)
    """
    from train.config import split_config
    from train.evaluation import eval_plan
    from train.run_config import RunConfig
    from train.targets import target_of

    run_dir = Path(run_dir)
    meta, cfg = run_record(run_dir)
    spec = dict(meta["spec"])
    target = target_of(spec)
    run = RunConfig.of(split_config(cfg)[0])
    if env_kwargs:
        if not isinstance(env_kwargs, dict):
            raise ConfigError(f"env_kwargs must be a mapping, got {env_kwargs!r}")
        run = run.replace(env_kwargs={**(run.env_kwargs or {}), **env_kwargs})
    if training:
        if scenario is not None:
            raise ConfigError("make_env(training=True) builds the run's training mixture; scenario must be None "
                              "(use training=False for one scenario)")
        return target.make_training_env(spec, run, int(rank), int(meta.get("seed", 0)))
    if run.eval_env_kwargs and target.uses_eval_env_kwargs:  # as the run's evaluator does
        run = run.replace(env_kwargs={**(run.env_kwargs or {}), **run.eval_env_kwargs, **(env_kwargs or {})})
    if scenario is None:
        scenario = eval_plan(run)[0][0]
    return target.make_env(spec, run, scenario, training=False)


def obs_normalizer(run_dir: str | Path, model_file: str = "model.zip"):
    """``obs -> clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` with the
    VecNormalize statistics saved with ``model_file`` of the run (what VecNormalize's
    ``normalize_obs`` did during training and evaluation), or None when the run's observations
    were not normalised (no ``normalize``, or ``norm_obs: false``)."""
    import numpy as np

    from train.artifacts import read_vecnormalize, vecnormalize_file

    run_dir = Path(run_dir)
    _, cfg = run_record(run_dir)
    norm = cfg.get("normalize")
    if not norm or (isinstance(norm, dict) and not norm.get("norm_obs", True)):
        return None
    path = run_dir / vecnormalize_file(model_file)
    if not path.exists():
        raise ConfigError(f"{run_dir}: {model_file} was trained on normalised observations but {path.name} "
                          "(its statistics) is missing")
    st = read_vecnormalize(path)
    mean, var = np.asarray(st["mean"]), np.asarray(st["var"])
    eps, clip = float(st["epsilon"]), float(st["clip_obs"])

    def normalize(obs):
        o = (np.asarray(obs, dtype=np.float64) - mean) / np.sqrt(var + eps)
        return np.clip(o, -clip, clip).astype(np.float32)

    return normalize
