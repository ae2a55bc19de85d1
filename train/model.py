"""The SB3 model of a run: algorithm class, policy kwargs (activation names), VecNormalize,
the model built from the run's config, and the behaviour-cloned warm start."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from smc_gym.errors import ConfigError
from train.run_config import RunConfig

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



def _policy_class(algo: str):
    if algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    return TD3Policy


def wrap_normalize(venv, run: RunConfig | Mapping[str, Any], gamma: float):
    norm = RunConfig.of(run).normalize
    if not norm:
        return venv
    from stable_baselines3.common.vec_env import VecNormalize

    kw = norm if isinstance(norm, dict) else {}
    return VecNormalize(venv, gamma=gamma, **kw)


def build_model(algo: str, algo_kw: dict[str, Any], run: RunConfig | Mapping[str, Any], venv, seed: int,
                tb: str | None):
    run = RunConfig.of(run)
    kw = dict(algo_kw)
    kw["policy_kwargs"] = policy_kwargs(kw.get("policy_kwargs"))
    if algo == "td3" and run.noise_type == "normal":
        from stable_baselines3.common.noise import NormalActionNoise

        m = venv.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(m), float(run.noise_std) * np.ones(m))
    for k in ("learning_rate", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm", "tau"):
        if isinstance(kw.get(k), str):
            try:
                kw[k] = float(kw[k])
            except ValueError:
                pass
    return _algo_cls(algo)(run.policy, venv, seed=seed, verbose=0, device="cpu", tensorboard_log=tb, **kw)


def _warm_start(model: Any, venv, ws: dict[str, Any], spec: dict[str, Any], seed: int) -> dict[str, Any]:
    """Behaviour-clone the run's ``warm_start`` expert into ``model`` (see :mod:`train.warmstart`)."""
    from train.warmstart import warm_start

    scale = ws.get("scale", spec.get("scale")) if isinstance(ws, dict) else None
    if scale is None:
        raise ConfigError("warm_start needs the residual scale: train a residual id, or give warm_start.scale")
    return warm_start(model, venv, ws, scale, seed)

