"""The model files of a run folder: ``<zip>`` (SB3), its VecNormalize statistics (``.npz``)
and its plain-JSON sidecar ``<zip>.json`` for the leaderboard (:mod:`eval.checkpoints`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from train import checkpoint as ck
from train.targets import target_of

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
    if not target_of(spec).single_env:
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
        if int(cfg.get("action_repeat") or 1) > 1:  # the action is held that many control steps
            d["agent_period"] = int(cfg["action_repeat"])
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

