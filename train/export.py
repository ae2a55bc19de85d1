"""Shipping a finished run: :func:`export_policy` writes the shipped-policy folder
(:mod:`agents.learned`) from a run folder, reading only safe formats."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import smc_gym
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.artifacts import read_vecnormalize, vecnormalize_file
from train.metadata import read_run
from train.model import _policy_class, policy_kwargs
from train.targets import plant_of, target_of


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
    meta, cfg = read_run(run_dir)
    spec, algo = meta["spec"], meta["algo"]
    if algo not in ("ppo", "sac", "td3"):
        raise ck.UnsafeRunFileError(f"{run_dir / 'run.json'}: unknown algo {algo!r}")
    zpath = run_dir / model_file
    params, _ = ck.read_zip_tensors(zpath)
    obs_dim, act_dim = target_of(spec).policy_dims(spec, cfg)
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
        desc["env_id"] = smc_gym.RESIDUAL_ENVS[spec["env_id"]][0] if spec["env_id"] in smc_gym.RESIDUAL_ENVS else spec["env_id"]
    else:
        desc["env_id"] = spec["env_id"]
        if int(cfg.get("action_repeat") or 1) > 1:  # RLPolicy holds its actor's output that many act calls
            desc["action_repeat"] = int(cfg["action_repeat"])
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
