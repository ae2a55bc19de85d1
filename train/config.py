"""Hyperparameters as YAML keyed by env id, in the layout of rl-baselines3-zoo.

Two files per algorithm in ``train/hyperparams/``, each keyed by env id
(``smc_gym/CartPoleResidual-v0``, ``usv_formation_v0``, ...) or ``default`` (used for ids
without an entry in that file):

* ``<algo>.yml`` (``ppo.yml``, ``sac.yml``, ``td3.yml``) is a file rl-baselines3-zoo reads as it
  is (``python -m rl_zoo3.train --algo ppo --env ID --gym-packages smc_gym -conf
  train/hyperparams/ppo.yml``): it holds only the run keys the zoo reads itself
  (:data:`ZOO_RUN_KEYS`: ``n_timesteps``, ``n_envs``, ``policy``, ``normalize``, ``env_kwargs``
  (passed to ``gym.make``), ``noise_type``/``noise_std`` (off-policy action noise)) and keywords
  of the SB3 algorithm (``learning_rate``, ``n_steps``, ``gamma``, ...), since the zoo passes
  every other key to the algorithm's constructor;
* ``<algo>.smc.yml`` holds smc-train's own run keys (:data:`SMC_KEYS`), which the zoo never
  sees: ``eval_env_kwargs`` (overrides for evaluation), ``train_scenarios`` (one is drawn per
  episode), ``eval_scenarios``, ``eval_seeds``, ``eval_episodes``, ``chatter_coef``
  (training-reward penalty per unit of normalised ``|u_k - u_(k-1)|``),
  ``abs_error_coef``/``abs_error_scale`` (training-reward penalty ``coef dt sum|e|/scale``,
  aligned with IAE), ``obs_indices`` (agent-observation entries kept), ``rescale_action`` (pure
  RL: the agent acts in [-1, 1], rescaled to the physical Box), ``termination_penalty``,
  ``action_coef`` (``coef dt mean(a^2)``), ``train_variants`` (env-kwarg overrides crossed with
  ``train_scenarios``), ``max_wall_time_s`` (training ends, as done, past this wall time),
  ``warm_start`` (behaviour cloning of a scripted expert before PPO, :mod:`train.warmstart`),
  ``base_action_in_obs`` (residual runs: append the normalised base action to the agent's
  observation, default true), ``train_seed_range``, ``select_by``, ``action_repeat`` (pure RL:
  the control steps each agent action is held for, :class:`train.shaping.ActionRepeat`; absent:
  1, and no default entry, so the resolved configs of existing recipes are unchanged). The file is optional (a
  hyperparameter folder of zoo files alone works); a key of the other kind in either file is
  refused, naming the file it belongs in.

``policy_kwargs`` is a plain mapping (``net_arch``, ``activation_fn`` as a name such as
``"tanh"``, ``log_std_init``), never a string to evaluate (the zoo evaluates strings; we don't
run code from config files; a name for ``activation_fn`` is smc-train's, the zoo needs a class,
so the shipped files leave it out).

Overrides: ``--config FILE`` (a YAML file with the same layout, both kinds of keys in one entry,
or a flat mapping applied to the env's entry) and ``--set key=value`` (value parsed as YAML;
dotted keys reach nested mappings: ``policy_kwargs.net_arch=[32,32]``).

The layout and the zoo command: docs/training.md#hyperparameter-files.

Every YAML here (hyperparameter files, ``--config``, ``--set`` values, a run's ``config.yml``)
is read by smc_gym's one safe loader (:mod:`smc_gym.yamlio`): plain data only, no anchors or
aliases, bounded size, ``3e-4`` read as a number, errors naming the file. :func:`dump_yaml`
writes without anchors/aliases, so :func:`load_yaml_file` reads a run's ``config.yml`` back.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from smc_gym.errors import ConfigError
from smc_gym.yamlio import SafeLoader, load_yaml, load_yaml_file
from smc_gym.yamlio import dump_yaml as _dump_text

__all__ = ["SafeLoader", "dump_yaml", "load_yaml_file", "parse_value", "resolve_config"]

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")
SMC_SUFFIX = ".smc.yml"  # <algo>.smc.yml: smc-train's own keys, beside the zoo's <algo>.yml

RUN_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "policy",
        "normalize",
        "env_kwargs",
        "train_scenarios",
        "eval_scenarios",
        "eval_seeds",
        "eval_episodes",
        "chatter_coef",
        "rescale_action",
        "train_seed_range",
        "noise_type",
        "noise_std",
        "obs_indices",
        "abs_error_coef",
        "abs_error_scale",
        "termination_penalty",
        "eval_env_kwargs",
        "action_coef",
        "train_variants",
        "max_wall_time_s",
        "warm_start",
        "base_action_in_obs",
        "select_by",
        "action_repeat",
    }
)
# The run keys rl-baselines3-zoo reads itself (rl_zoo3/exp_manager.py pops them before building
# the algorithm); they stay in <algo>.yml. The zoo pops a few more (frame_stack, env_wrapper,
# vec_env_wrapper, callback, monitor_kwargs) that smc-train does not take.
ZOO_RUN_KEYS = frozenset({"n_timesteps", "n_envs", "policy", "normalize", "env_kwargs", "noise_type", "noise_std"})
# smc-train's own run keys: the zoo would pass them to the algorithm, so they live in <algo>.smc.yml.
SMC_KEYS = RUN_KEYS - ZOO_RUN_KEYS

# Defaults of the run keys (the algorithm's own defaults come from SB3).
RUN_DEFAULTS: dict[str, Any] = {
    "n_timesteps": 100_000,
    "n_envs": 1,
    "policy": "MlpPolicy",
    "normalize": False,
    "env_kwargs": {},
    "train_scenarios": None,
    "eval_scenarios": None,
    "eval_seeds": [900, 1000],  # [start, stop): range(900, 1000)
    "eval_episodes": 10,
    "chatter_coef": 0.0,
    "rescale_action": True,
    "train_seed_range": [0, 900],  # [start, stop): episode seeds drawn from range(0, 900)
    "noise_type": None,  # off-policy action noise: "normal" (TD3)
    "noise_std": 0.1,
    "obs_indices": None,  # keep only these agent-observation entries (None: all)
    "abs_error_coef": 0.0,  # training reward - coef * dt * sum|e| / abs_error_scale
    "abs_error_scale": 1.0,
    "termination_penalty": 0.0,  # training reward - this on termination (fallen/diverged)
    "eval_env_kwargs": {},  # env_kwargs overrides for the periodic evaluation (e.g. full-length episodes)
    "train_variants": None,  # env-kwarg overrides crossed with train_scenarios (one member per episode)
    "max_wall_time_s": None,  # stop training (status done) once the run's wall time exceeds this (s)
    "action_coef": 0.0,  # training reward - coef * dt * mean(a^2) (agent action in [-1, 1])
    "warm_start": None,  # behaviour cloning of a scripted expert before PPO (train/warmstart.py)
    "base_action_in_obs": True,  # residual runs: the agent also sees u_base / action_high
    "select_by": "return",  # best_model.zip by mean evaluation return, or "log_iae" (mean log IAE, lower wins)
}


def parse_value(text: str) -> Any:
    """A ``--set`` value: YAML scalar/list/mapping (``3e-4``, ``[64, 64]``, ``true``, ``tanh``)."""
    v = load_yaml(text, f"--set value {text!r}")
    # a plain string that Python reads as a float (e.g. "inf") is taken as that float
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def apply_set(cfg: dict[str, Any], items: list[str]) -> dict[str, Any]:
    """Apply ``key=value`` overrides (dotted keys for nested mappings) to a copy of ``cfg``."""
    out = copy.deepcopy(cfg)
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        parts = key.strip().split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {item!r}: {p!r} is not a mapping (it is {nxt!r})")
            node = nxt
        node[parts[-1]] = parse_value(val)
    return out


def _load_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} not found")
    data = load_yaml_file(path) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping (env id -> hyperparameters)")
    return data


def _entry(table: dict[str, Any], env_id: str) -> dict[str, Any] | None:
    if env_id in table:
        return copy.deepcopy(table[env_id] or {})
    return None


def resolve_config(
    env_id: str,
    algo: str,
    config_file: str | Path | None = None,
    overrides: list[str] | None = None,
    hyperparams_dir: Path = HYPERPARAMS_DIR,
) -> dict[str, Any]:
    """The resolved config of one run: run defaults < ``<algo>.yml`` entry < ``<algo>.smc.yml``
    entry < ``--config`` < ``--set``.

    Each shipped file contributes the env id's entry, else its ``default`` entry (the two files
    hold disjoint keys, so their order does not matter). A ``--config`` file is either in the
    same layout (it then contributes its ``env_id``/``default`` entry, with keys of both kinds)
    or a flat mapping of hyperparameters.
    """
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}; allowed: {list(ALGOS)}")
    zoo_path = hyperparams_dir / f"{algo}.yml"
    base = _file_entry(_load_yaml(zoo_path), env_id)
    _check_layout(base, zoo_path, SMC_KEYS, f"{algo}{SMC_SUFFIX}", "smc-train's own key: rl_zoo3 would pass it "
                  f"to the {algo.upper()} constructor")
    smc_path = hyperparams_dir / f"{algo}{SMC_SUFFIX}"
    own = _file_entry(_load_yaml(smc_path), env_id) if smc_path.is_file() else {}
    _check_layout(own, smc_path, set(own) - SMC_KEYS, f"{algo}.yml", "not one of smc-train's own keys "
                  f"{sorted(SMC_KEYS)}")
    cfg: dict[str, Any] = copy.deepcopy(RUN_DEFAULTS)
    _merge(cfg, base)
    _merge(cfg, own)
    if config_file is not None:
        extra = _load_yaml(Path(config_file))
        layered = _entry(extra, env_id)
        if layered is None and "default" in extra and isinstance(extra["default"], dict):
            layered = copy.deepcopy(extra["default"])
        _merge(cfg, extra if layered is None else layered)
    cfg = apply_set(cfg, overrides or [])
    return cfg


def _file_entry(table: dict[str, Any], env_id: str) -> dict[str, Any]:
    """A hyperparameter file's entry for ``env_id``, else its ``default`` entry, else ``{}``."""
    entry = _entry(table, env_id)
    if entry is None:
        entry = _entry(table, "default") or {}
    if not isinstance(entry, dict):
        raise ConfigError(f"entry {env_id!r}: must be a mapping of hyperparameters, got {type(entry).__name__}")
    return entry


def _check_layout(entry: dict[str, Any], path: Path, refused: Any, home: str, why: str) -> None:
    """Refuse the keys of ``entry`` that belong in the other file (``home``)."""
    bad = sorted(k for k in entry if k in refused)
    if bad:
        raise ConfigError(f"{path}: key {bad[0]!r} does not belong in this file ({why}); move it to "
                          f"{home} (all misplaced keys: {bad})")


def _merge(dst: dict[str, Any], src: dict[str, Any]) -> None:
    """Recursive update: nested mappings (env_kwargs, policy_kwargs) merge key by key."""
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def split_config(cfg: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(run keys, algorithm keywords) of a resolved config."""
    run = {k: v for k, v in cfg.items() if k in RUN_KEYS}
    algo = {k: v for k, v in cfg.items() if k not in RUN_KEYS}
    return run, algo


def dump_yaml(cfg: dict[str, Any], path: Path) -> None:
    """Write a run's config (no anchors/aliases: a shared value is written out each time)."""
    from train.checkpoint import atomic_write_text

    atomic_write_text(path, _dump_text(cfg, sort_keys=True))
