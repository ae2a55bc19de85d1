"""Validation of ``smc-train``'s flags and of a run's resolved config, before anything is trained.

Every check raises :class:`smc_gym.errors.ConfigError` with a one-line message naming the flag
(``--timesteps``) or the config key (``n_steps``, ``policy_kwargs.net_arch``, ``warm_start.kp``)
and what is allowed; ``smc-train`` prints it as ``smc-train: error: ...`` and exits with 2.
:func:`check_run` is called by :func:`train.runner.train` once the config is resolved and
before the run folder is created, so nothing half-made is left behind.

What is checked:

* the flags (:func:`check_args`): ``--env`` is an smc_gym id, ``--timesteps``/``--n-envs``/
  ``--threads`` >= 1, ``--eval-freq``/``--checkpoint-freq`` >= 0, ``--seed`` in [0, 2**32),
  ``--algo``, ``--vec``;
* every config key is a run key (:data:`train.config.RUN_KEYS`) or a keyword of the
  algorithm's constructor (read from ``PPO/SAC/TD3.__init__``), except those smc-train sets
  itself (``seed``, ``device``, ``verbose``, ``tensorboard_log``, ``action_noise`` -> ``noise_type``)
  or that need a Python class (``*_buffer_class``); ``policy_kwargs`` keys against the policy
  class's constructor;
* types and ranges of the algorithm keywords (:data:`ALGO_CHECKS`) and of every run key
  (:data:`RUN_CHECKS`), plus SB3's own cross-checks (PPO ``n_steps * n_envs > 1``,
  ``batch_size > 1``; episodic ``train_freq`` with one env);
* the envs of the run can be built: each member of the training mixture (``train_scenarios``
  x ``train_variants`` over ``env_kwargs``, with ``obs_indices``) and each evaluation env
  (``eval_scenarios``, ``eval_env_kwargs``), so an unknown env kwarg, scenario or base
  controller, or an out-of-range observation index, is reported before training.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable, Mapping
from typing import Any

from smc_gym.errors import ConfigError
from train.checks import (  # noqa: F401 - the value checks (re-exported)
    _as_float,
    _fail,
    _is_int,
    boolean,
    index_list,
    int_at_least,
    mapping,
    name_list,
    nonneg,
    nonneg_int,
    number,
    one_of,
    pos,
    pos_int,
    seed_range,
    train_freq,
    unit,
    variants,
)
from train.targets import VEC_MODES

# SB3 policy aliases that fit the smc_gym envs (1-D Box observations; CnnPolicy needs images,
# MultiInputPolicy a Dict space)
POLICIES = ("MlpPolicy",)
MAX_SEED = 2**32 - 1  # numpy's legacy seeding (SB3's set_random_seed) takes [0, 2**32)

# Constructor keywords smc-train passes itself, or that a YAML value cannot express.
SET_BY_SMC_TRAIN = {
    "env": "the env comes from --env",
    "policy": "policy is a run key",
    "seed": "the seed is set with --seed",
    "verbose": "set by smc-train",
    "device": "smc-train trains on the CPU",
    "tensorboard_log": "written to <run>/tb by smc-train",
    "_init_setup_model": "set by smc-train",
    "action_noise": "use the run keys noise_type/noise_std",
    "rollout_buffer_class": "a Python class cannot come from a config file",
    "replay_buffer_class": "a Python class cannot come from a config file",
}
POLICY_KWARGS_REFUSED = {
    "use_sde": "use the top-level key use_sde (the algorithm passes it to the policy)",
    "features_extractor_class": "a Python class cannot come from a config file",
    "optimizer_class": "a Python class cannot come from a config file",
    "lr_schedule": "set by the algorithm from learning_rate",
    "observation_space": "set from the env",
    "action_space": "set from the env",
}



# Algorithm keywords (PPO/SAC/TD3 constructors) with a type/range check; the others of a
# constructor are accepted as they are.
ALGO_CHECKS: dict[str, Callable[[str, Any, str], None]] = {
    "learning_rate": pos,
    "n_steps": pos_int,
    "batch_size": pos_int,
    "n_epochs": pos_int,
    "buffer_size": pos_int,
    "learning_starts": nonneg_int,
    "train_freq": train_freq,
    "gradient_steps": int_at_least(1, also=(-1,)),  # -1: as many gradient steps as env steps (SB3)
    "gamma": unit,
    "gae_lambda": unit,
    "tau": unit,
    "clip_range": pos,
    "clip_range_vf": number(0.0, optional=True),
    "normalize_advantage": boolean,
    "vf_coef": nonneg,
    "max_grad_norm": pos,
    "use_sde": boolean,
    "use_sde_at_warmup": boolean,
    "sde_sample_freq": int_at_least(1, also=(-1,)),
    "target_kl": number(0.0, optional=True),
    "stats_window_size": pos_int,
    "optimize_memory_usage": boolean,
    "target_update_interval": pos_int,
    "target_entropy": number(words=("auto",)),
    "policy_delay": pos_int,
    "target_policy_noise": nonneg,
    "target_noise_clip": nonneg,
    "rollout_buffer_kwargs": mapping(),
    "replay_buffer_kwargs": mapping(),
    "policy_kwargs": mapping(),
}
# ent_coef: PPO's is a weight >= 0; SAC's may also be learned ("auto", "auto_0.1")
ENT_COEF = {"ppo": nonneg, "sac": number(0.0, words=("auto", "auto_"))}


def _selectable(key: str, v: Any, what: str = "") -> None:
    from train.evaluation import SELECT_BY

    one_of(*SELECT_BY)(key, v, what)


def _normalize(key: str, v: Any, what: str = "") -> None:
    if isinstance(v, bool):
        return
    if not isinstance(v, dict):
        _fail(key, v, "true, false or a mapping of VecNormalize options", what)
    from stable_baselines3.common.vec_env import VecNormalize

    allowed = set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv", "gamma"}
    _unknown(v, allowed, key, "VecNormalize option (its gamma is the algorithm's)")
    for k in ("training", "norm_obs", "norm_reward"):
        if k in v:
            boolean(f"{key}.{k}", v[k])
    for k in ("clip_obs", "clip_reward", "epsilon"):
        if k in v:
            pos(f"{key}.{k}", v[k])


RUN_CHECKS: dict[str, Callable[[str, Any, str], None]] = {
    "n_timesteps": pos_int,
    "n_envs": pos_int,
    "policy": lambda k, v, w="": None,  # checked against the algorithm's policy aliases
    "normalize": _normalize,
    "env_kwargs": mapping(),
    "eval_env_kwargs": mapping(),
    "train_scenarios": name_list,
    "eval_scenarios": name_list,
    "eval_seeds": seed_range,
    "train_seed_range": seed_range,
    "eval_episodes": pos_int,
    "chatter_coef": number(0.0, lo_open=False, optional=True),
    "abs_error_coef": number(0.0, lo_open=False, optional=True),
    "abs_error_scale": number(0.0, optional=True),
    "action_coef": number(0.0, lo_open=False, optional=True),
    "termination_penalty": number(0.0, lo_open=False, optional=True),
    "rescale_action": boolean,
    "base_action_in_obs": boolean,
    "noise_type": one_of(None, "normal"),
    "noise_std": pos,
    "obs_indices": index_list(),
    "train_variants": variants,
    "max_wall_time_s": number(0.0, optional=True),
    "warm_start": lambda k, v, w="": None,  # see _check_warm_start
    "select_by": _selectable,
    "action_repeat": int_at_least(1, optional=True),
}

# warm_start: its keys (train.warmstart.DEFAULTS plus the expert's), with checks
WARM_START_CHECKS: dict[str, Callable[[str, Any, str], None]] = {
    "expert": one_of("pd", "usv_pd"),
    "y": index_list(False), "r": index_list(False), "yd": index_list(), "rd": index_list(),
    "kp": lambda k, v, w="": None, "kd": lambda k, v, w="": None, "scale": lambda k, v, w="": None,
    "steps": pos_int, "epochs": pos_int, "lr": pos, "batch_size": pos_int, "value_epochs": nonneg_int,
    "log_std": number(optional=True), "loss": one_of("mse", "relative"), "rel_eps": pos,
    "dagger_rounds": nonneg_int, "dagger_steps": int_at_least(1, optional=True),
    "dagger_epochs": int_at_least(1, optional=True),
}


# ------------------------------------------------------------------------------ helpers
def _unknown(given: Mapping[str, Any], allowed: set[str], where: str, kind: str) -> None:
    for k in given:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"unknown {kind} {where + '.' if where else ''}{k}{hint}; allowed: {sorted(allowed)}")


def _algo_cls(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigError(f"--algo {algo!r}: must be one of {sorted(classes)}")
    return classes[algo]


def algo_keywords(algo: str) -> set[str]:
    """The constructor keywords of ``algo`` a config may set (from its ``__init__`` signature)."""
    params = inspect.signature(_algo_cls(algo).__init__).parameters
    return {k for k in params if k != "self" and k not in SET_BY_SMC_TRAIN}


def env_ids() -> list[str]:
    import smc_gym
    from train.targets import MULTIAGENT_IDS

    return sorted(smc_gym.RESIDUAL_ENVS) + sorted(smc_gym.ENVS) + list(MULTIAGENT_IDS)


# ------------------------------------------------------------------------------- checks
def check_args(args: Mapping[str, Any]) -> None:
    """The flags of ``smc-train`` (a :class:`train.cli.TrainArgs` as a dict; missing keys: defaults)."""
    if args.get("env") is not None and args.get("resume") is None:
        if args["env"] not in env_ids():
            raise ConfigError(f"--env {args['env']!r} is not an smc_gym env id; allowed: {env_ids()}")
    if args.get("algo") is not None and args.get("resume") is None:
        _algo_cls(str(args["algo"]))
    flags = {"timesteps": int_at_least(1, optional=True), "n_envs": int_at_least(1, optional=True),
             "threads": int_at_least(1, optional=True), "seed": int_at_least(0, optional=True),
             "eval_freq": int_at_least(0, optional=True), "checkpoint_freq": int_at_least(0, optional=True),
             "keep_checkpoints": int_at_least(0, optional=True)}
    seed = args.get("seed")
    if _is_int(seed) and int(seed) > MAX_SEED:
        raise ConfigError(f"--seed {seed!r}: must be an integer in [0, {MAX_SEED}]")
    for name, check in flags.items():
        v = args.get(name)
        if v is not None and not (_is_int(v) and _ok(check, name, v)):
            extra = {"eval_freq": " (0: only at the end)", "checkpoint_freq": " (0: only at the end)",
                     "keep_checkpoints": " (0: keep every checkpoint)"}.get(name, "")
            lo = 0 if name in ("seed", "eval_freq", "checkpoint_freq", "keep_checkpoints") else 1
            raise ConfigError(f"--{name.replace('_', '-')} {v!r}: must be an integer >= {lo}{extra}")
    if args.get("vec") is not None and args["vec"] not in VEC_MODES:
        raise ConfigError(f"--vec {args['vec']!r}: must be one of {list(VEC_MODES)}")


def check_base(base: str | None, spec: Mapping[str, Any]) -> None:
    """``--base``: a controller registered for the env's plant (agents.list_policies)."""
    if base is None:
        return
    from agents import list_policies
    from train.targets import plant_of

    plant = plant_of(spec["env_id"])
    names = list_policies(plant) if plant else list_policies()
    if base not in names:
        raise ConfigError(f"--base {base!r}: not a registered {plant or ''} controller; allowed: {names}")


def _ok(check, key, v) -> bool:
    try:
        check(key, v)
    except ConfigError:
        return False
    return True


def check_config(cfg: Mapping[str, Any], algo: str, spec: Mapping[str, Any] | None = None) -> None:
    """Keys, types and ranges of a resolved config (run keys + algorithm keywords)."""
    from train.config import RUN_KEYS

    cls = _algo_cls(algo)
    kw = algo_keywords(algo)
    name = cls.__name__
    for key, v in cfg.items():
        if key in RUN_KEYS:
            RUN_CHECKS.get(key, lambda k, v, w="": None)(key, v, "run key")
            continue
        if key in SET_BY_SMC_TRAIN:
            raise ConfigError(f"config key {key!r} cannot be set: {SET_BY_SMC_TRAIN[key]}")
        if key not in kw:
            allowed = sorted(RUN_KEYS | kw)
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"unknown hyperparameter {key!r} for {algo}{hint}: neither a run key nor a {name} "
                              f"keyword; allowed: {allowed}")
        check = ENT_COEF.get(algo, nonneg) if key == "ent_coef" else ALGO_CHECKS.get(key)
        if check is not None:
            check(key, v, f"{name} hyperparameter")
    policy = cfg.get("policy", "MlpPolicy")
    if policy not in POLICIES:
        raise ConfigError(f"policy={policy!r}: must be one of {list(POLICIES)} (the smc_gym envs observe a vector)")
    _check_policy_kwargs(cfg.get("policy_kwargs"), cls.policy_aliases[policy], algo)
    lo, hi = cfg.get("eval_seeds") or (900, 1000)
    if int(cfg.get("eval_episodes") or 10) > int(hi) - int(lo):
        raise ConfigError(f"eval_episodes={cfg.get('eval_episodes')!r}: more than the {int(hi) - int(lo)} seeds of "
                          f"eval_seeds={[lo, hi]!r} (each evaluation episode has its own seed)")
    n_envs = int(cfg.get("n_envs") or 1)
    if algo == "ppo":
        n_steps = int(cfg.get("n_steps", 2048))
        if n_steps * n_envs <= 1:
            raise ConfigError(f"n_steps={n_steps} with n_envs={n_envs}: PPO needs n_steps * n_envs > 1")
        if cfg.get("normalize_advantage", True) and int(cfg.get("batch_size", 64)) <= 1:
            raise ConfigError(f"batch_size={cfg.get('batch_size')!r}: PPO needs batch_size > 1 "
                              "(or normalize_advantage: false)")
    tf = cfg.get("train_freq")
    if isinstance(tf, (list, tuple)) and tf[1] == "episode" and n_envs > 1:
        raise ConfigError(f"train_freq={tf!r}: episodic training needs n_envs=1, got n_envs={n_envs}")
    if cfg.get("noise_type") is not None and algo != "td3":
        raise ConfigError(f"noise_type={cfg['noise_type']!r}: action noise is a td3 run key (algo is {algo})")
    _check_warm_start(cfg.get("warm_start"), algo, spec)


def _check_policy_kwargs(pk: Any, policy_cls: type, algo: str) -> None:
    if not pk:
        return
    from train.model import ACTIVATIONS

    params = set(inspect.signature(policy_cls.__init__).parameters) - {"self"}
    for k in pk:
        if k in POLICY_KWARGS_REFUSED:
            raise ConfigError(f"policy_kwargs.{k} cannot be set: {POLICY_KWARGS_REFUSED[k]}")
    _unknown(pk, params - set(POLICY_KWARGS_REFUSED), "policy_kwargs", f"{policy_cls.__name__} keyword")
    what = f"{policy_cls.__name__} keyword"
    if "activation_fn" in pk and not (isinstance(pk["activation_fn"], str) and pk["activation_fn"].lower() in ACTIVATIONS):
        _fail("policy_kwargs.activation_fn", pk["activation_fn"], f"one of {sorted(ACTIVATIONS)}", what)
    if "net_arch" in pk:
        na = pk["net_arch"]
        heads = ("pi", "vf") if algo == "ppo" else ("pi", "qf")

        def layers(v: Any) -> bool:
            return isinstance(v, list) and all(_is_int(x) and int(x) >= 1 for x in v)

        if not (layers(na) or (isinstance(na, dict) and na and set(na) <= set(heads) and all(map(layers, na.values())))):
            _fail("policy_kwargs.net_arch", na, f"a list of layer sizes >= 1 or a mapping {{{', '.join(heads)}: [sizes]}}",
                  what)
    for k in ("ortho_init", "full_std", "use_expln", "squash_output", "share_features_extractor", "normalize_images"):
        if k in pk:
            boolean(f"policy_kwargs.{k}", pk[k], what)
    if "log_std_init" in pk:
        number()("policy_kwargs.log_std_init", pk["log_std_init"], what)
    if "n_critics" in pk:
        pos_int("policy_kwargs.n_critics", pk["n_critics"], what)
    if "clip_mean" in pk:
        pos("policy_kwargs.clip_mean", pk["clip_mean"], what)
    for k in ("optimizer_kwargs", "features_extractor_kwargs"):
        if k in pk:
            mapping()(f"policy_kwargs.{k}", pk[k], what)


def _check_warm_start(ws: Any, algo: str, spec: Mapping[str, Any] | None) -> None:
    if not ws:
        return
    if not isinstance(ws, dict):
        _fail("warm_start", ws, "a mapping (expert: pd, ...) or null", "run key")
    if algo != "ppo":
        raise ConfigError(f"warm_start: behaviour cloning supports ppo only (algo is {algo})")
    _unknown(ws, set(WARM_START_CHECKS), "warm_start", "warm_start key")
    for k, v in ws.items():
        WARM_START_CHECKS[k](f"warm_start.{k}", v, "run key")
    from train.warmstart import make_expert, resolve

    make_expert(resolve(ws), [1.0])  # the expert's name and required keys
    if spec is not None and ws.get("scale") is None and spec.get("scale") is None:
        raise ConfigError("warm_start needs the residual scale: train a residual id, or give warm_start.scale")


def _build(fn: Callable[..., Any], fn_args: tuple, what: str) -> Any:
    from smc_gym.errors import SmcGymError

    try:
        return fn(*fn_args)
    except SmcGymError as exc:
        raise ConfigError(f"{what}: {exc}") from exc
    except (TypeError, ValueError, KeyError) as exc:  # e.g. an unknown env kwarg (gym.make's TypeError)
        raise ConfigError(f"{what}: {exc}") from exc


def check_envs(spec: Mapping[str, Any], cfg: Mapping[str, Any]) -> None:
    """Build (and close) every env the run will use: each training-mixture member and each
    evaluation env, so a bad env kwarg, scenario, base or ``obs_indices`` fails now."""
    from train.config import split_config
    from train.envs import train_mixture
    from train.evaluation import eval_plan
    from train.run_config import RunConfig
    from train.targets import plant_of, target_of

    run = RunConfig.of(split_config(dict(cfg))[0])
    plant = plant_of(spec["env_id"])
    try:
        from smc_gym.scenarios import list_scenarios

        known = set(list_scenarios(plant)) if plant else None
    except Exception:  # noqa: BLE001 - no scenario data for this plant: the env build decides
        known = None
    for key in ("train_scenarios", "eval_scenarios"):
        for s in getattr(run, key) or []:
            if known is not None and s not in known:
                raise ConfigError(f"{key}: unknown scenario {s!r} for plant {plant!r}; allowed: {sorted(known)}")
    target = target_of(spec)
    erun = run
    if run.eval_env_kwargs and target.uses_eval_env_kwargs:  # as the evaluators do
        erun = run.replace(env_kwargs={**(run.env_kwargs or {}), **run.eval_env_kwargs})
    eval_scen = list(dict.fromkeys(sc for sc, _ in eval_plan(run)))

    def make(sc, r, training):
        return target.make_env(dict(spec), r, sc, training)
    built = []
    try:
        obs_dim = None
        for sc, r in train_mixture(run):
            env = _build(make, (sc, r, True), f"training env (scenario {sc!r}, env_kwargs {r.env_kwargs})")
            built.append(env)
            if obs_dim is None and target.single_env:
                obs_dim = int(env.observation_space.shape[0])
        for sc in eval_scen:
            built.append(_build(make, (sc, erun, False),
                                f"evaluation env (scenario {sc!r}, env_kwargs+eval_env_kwargs {erun.env_kwargs})"))
        ws = run.warm_start
        if ws and obs_dim is not None:
            for k in ("y", "r", "yd", "rd"):
                for i in ws.get(k) or []:
                    if not -obs_dim <= int(i) < obs_dim:
                        raise ConfigError(f"warm_start.{k}={ws[k]!r}: indices into the agent observation of size "
                                          f"{obs_dim} (after obs_indices) must be in [0, {obs_dim})")
    finally:
        for env in built:
            try:
                env.close()
            except Exception:  # noqa: BLE001
                pass


def check_run(args: Mapping[str, Any], spec: Mapping[str, Any], cfg: Mapping[str, Any]) -> None:
    """Everything before a new run: its flags, its resolved config, and its envs (see module doc)."""
    check_args(args)
    check_base(args.get("base"), spec)
    check_config(cfg, str(args.get("algo") or "ppo"), spec)
    check_envs(spec, cfg)
