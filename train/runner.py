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

The concerns live in their own modules: :mod:`train.shaping` (training wrappers),
:mod:`train.envs` (one env, the training mixture and sub-envs), :mod:`train.targets` (what
``--env`` trains and the table of training targets: vec env and evaluator per kind),
:mod:`train.evaluation` (the periodic evaluation), :mod:`train.callbacks`,
:mod:`train.model`, :mod:`train.artifacts` (model files, statistics, sidecars),
:mod:`train.metadata`, :mod:`train.export` (shipping) and :mod:`train.run_config` (the typed
run keys); the acceptance grid of the shipped policies is :mod:`eval.acceptance`. This
module runs a training segment and keeps the names other code imports from it.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import smc_gym
from eval.acceptance import (  # noqa: F401 - re-exported (scripts and tests import them from here)
    PAPER_SCENARIOS,
    PLAIN_IDS,
    SHIPPED_EVAL_SEEDS,
    acceptance_settings,
    grid_eval,
    heldout_stats,
    policy_episode,
    record_shipped_eval,
    scenario_setting,
)
from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.artifacts import (  # noqa: F401 - re-exported
    BEST_VECNORMALIZE,
    FINAL_VECNORMALIZE,
    read_vecnormalize,
    save_model_files,
    save_vecnormalize,
    sidecar,
    vecnormalize_file,
)
from train.callbacks import (  # noqa: F401 - re-exported
    LearnClock,
    ProgressDisplay,
    make_eval_callback,
    make_progress_callback,
    make_wall_limit_callback,
)
from train.config import dump_yaml, resolve_config, split_config
from train.envs import (  # noqa: F401 - re-exported
    TRAIN_SCENARIOS,
    default_train_scenarios,
    make_single_env,
    train_env_fn,
    train_mixture,
)
from train.evaluation import (  # noqa: F401
    SELECT_BY,
    Evaluator,
    base_evaluation,
    comparison,
    episode_metrics,
    eval_plan,
    selection_score,
)
from train.export import export_policy  # noqa: F401 - re-exported
from train.metadata import (
    _now,
    default_run_dir,
    git_info,
    read_run,
    tensorboard_available,
    versions,
)
from train.model import ACTIVATIONS, _warm_start, build_model, policy_kwargs, wrap_normalize  # noqa: F401
from train.run_config import RunConfig
from train.shaping import *  # noqa: F403 - re-exported: the shaping wrappers (train.shaping.__all__)
from train.targets import (  # noqa: F401 - re-exported
    MULTIAGENT_IDS,
    NATIVE_MIN_ENVS_PER_MEMBER,
    TARGETS,
    choose_vec,
    plant_of,
    resolve_env,
    target_of,
)
from train.validate import check_run

_read_run = read_run  # the reader ``--resume`` uses (older name)


def __getattr__(name: str):
    if name == "ACCEPTANCE_SETTINGS":  # eval.acceptance builds it on first use
        return acceptance_settings()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def build_vec_env(spec: dict[str, Any], run: RunConfig | dict[str, Any], seed: int, n_envs: int, vec: str):
    """The training VecEnv of the run's target (:data:`train.targets.TARGETS`)."""
    return target_of(spec).build_vec_env(spec, run, seed, n_envs, vec)


# ------------------------------------------------------------------------------- training
def train(args: dict[str, Any], argv: list[str] | None = None) -> tuple[Path, int]:
    """A new run from CLI-style ``args`` (see :class:`train.cli.TrainArgs`); returns (run dir, exit code)."""
    spec = resolve_env(args["env"], args.get("base"))
    # (a multi-agent spec's env_id is its --env: usv_formation_v0)
    cfg = resolve_config(spec["env_id"], args["algo"], args.get("config"), args.get("set"))
    if args.get("timesteps") is not None:
        cfg["n_timesteps"] = int(args["timesteps"])
    if args.get("n_envs") is not None:
        cfg["n_envs"] = int(args["n_envs"])
    if not cfg.get("train_scenarios"):
        cfg["train_scenarios"] = default_train_scenarios(plant_of(spec["env_id"]))
    # flags, hyperparameters, run keys, envs: refused before the run folder exists
    check_run(args, spec, cfg)
    choose_vec(spec, RunConfig.of(split_config(cfg)[0]), int(cfg.get("n_envs") or 1), args.get("vec"))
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
        "action_repeat": int(cfg.get("action_repeat") or 1),  # control steps per agent step (pure RL)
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



def resume(run_dir: str | Path, argv: list[str] | None = None, overrides: dict[str, Any] | None = None) -> tuple[Path, int]:
    """Continue ``run_dir`` from its last checkpoint until its requested total timesteps.

    ``overrides`` are the flags given with ``--resume`` (only those given): ``progress``,
    ``vec``, ``threads`` and ``timesteps`` (a new total) may change; any other flag must equal
    the run's recorded value (accepted then), a conflicting one is refused. A run with no
    complete checkpoint (it crashed before its first) is started afresh from its recorded
    config, saying so on stderr."""
    run_dir = Path(run_dir)
    meta, cfg = read_run(run_dir)
    args = dict(meta["args"])
    overrides = {k: v for k, v in dict(overrides or {}).items() if k != "resume" and v is not None}
    conflicts = [(k, args.get(k), v) for k, v in overrides.items()
                 if k not in RESUME_MAY_CHANGE and not _same_flag(k, args.get(k), v)]
    if conflicts:
        said = "; ".join(f"--{k.replace('_', '-')} {v!r} (recorded: {old!r})" for k, old, v in conflicts)
        raise ConfigError(f"{run_dir}: --resume continues the run as it was started; these flags conflict with its "
                          f"recorded values: {said}. Drop them (only --timesteps, --vec, --threads, --no-progress may "
                          f"change), or start a new run with another --out")
    _check_vec_switch(run_dir, meta, cfg, overrides.get("vec"))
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


def _check_vec_switch(run_dir: Path, meta: dict[str, Any], cfg: dict[str, Any], vec: str | None) -> None:
    """``--resume --vec``: dummy and subproc run the same single envs (either may continue the
    other), the native batch does not (its checkpoints replay batch slots)."""
    if vec is None:
        return
    done = [s.get("vec") for s in meta.get("segments") or [] if s.get("vec")]
    was = done[-1] if done else meta["args"].get("vec")
    if was is None:
        was = choose_vec(meta["spec"], RunConfig.of(split_config(cfg)[0]), int(cfg.get("n_envs") or 1), None)
    if (vec == "native") != (was == "native"):
        raise ConfigError(f"{run_dir}: trained with --vec {was}; --resume --vec {vec} would train another batch "
                          f"(native and dummy/subproc checkpoints differ): resume with --vec {was}, or drop --vec")


def _run_segment(run_dir: Path, meta: dict[str, Any], cfg: dict[str, Any], args: dict[str, Any], resume: bool) -> int:
    import torch

    torch.set_num_threads(int(args.get("threads") or 1))
    t0 = time.time()
    stopper = ck.GracefulExit().install()
    spec = meta["spec"]
    algo = meta["algo"]
    seed = int(meta["seed"])
    run_keys, algo_kw = split_config(cfg)
    run = RunConfig.of(run_keys)  # the typed run keys (config.yml keeps the mapping)
    n_envs = int(cfg.get("n_envs") or 1)
    target = int(cfg["n_timesteps"])
    # checkpoints kept (0: every one); a run recorded before the flag existed keeps 2
    keep = 2 if args.get("keep_checkpoints") is None else int(args["keep_checkpoints"])
    display = ProgressDisplay(target, int(meta.get("timesteps") or 0), enabled=bool(args.get("progress", True)))
    display.phase("building the envs and the model")
    try:
        vec = choose_vec(spec, run, n_envs, args.get("vec"))
        venv = build_vec_env(spec, run, seed, n_envs, vec)
    except BaseException:
        display.close()
        raise
    tb = str(run_dir / "tb") if tensorboard_available() else None
    state: dict[str, Any] = {}
    clock = LearnClock()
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
        elif run.warm_start:
            display.phase("warm start (behaviour cloning, see run.json warm_start)")
            meta["warm_start"] = _warm_start(model, venv, run.warm_start, spec, seed)
            # a run interrupted from here resumes from the warm-started weights
            ck.save_checkpoint(model, run_dir, {"wall_time_s": time.time() - t0, "eval": None}, keep=keep)
        elif keep == 0:
            # every checkpoint kept: the first point of the learning curve is the initial policy
            # (saving draws no random number, so the training is the same as without it)
            ck.save_checkpoint(model, run_dir, {"wall_time_s": time.time() - t0, "eval": None}, keep=keep)
        ck.atomic_write_json(run_dir / "run.json", meta)
        display.update(int(model.num_timesteps))
        evaluator = target_of(spec).build_evaluator(spec, run)
        elapsed_before = float(meta.get("wall_time_s", 0.0))
        from stable_baselines3.common.callbacks import CallbackList

        eval_cb = make_eval_callback(run_dir, clock.timed(evaluator), int(args.get("eval_freq") or 0), stopper,
                                     select_by=str(run.select_by or "return"), restore=state.get("eval"),
                                     save_best=lambda m: save_model_files(m, run_dir, "best_model.zip", spec, cfg, algo))

        def extra() -> dict[str, Any]:
            return {"wall_time_s": elapsed_before + time.time() - t0, "eval": eval_cb.get_state()}

        wall_cb = make_wall_limit_callback(run.max_wall_time_s, lambda: elapsed_before + time.time() - t0)
        noise = state.get("action_noise")
        cbs = CallbackList([
            ck.make_callbacks(run_dir, int(args.get("checkpoint_freq") or 0), stopper, extra,
                              on_training_start=lambda m: ck.restore_action_noise(m, noise), keep=keep),
            eval_cb,
            wall_cb,
            make_progress_callback(display, clock),
        ])
        remaining = target - int(model.num_timesteps)
        start_steps = int(model.num_timesteps)
        stopped_at: Path | None = None
        if remaining > 0 and not stopper.requested:
            try:
                clock.start(start_steps)
                model.learn(remaining, callback=cbs, reset_num_timesteps=not resume,
                            progress_bar=False, tb_log_name="run")
            except ck.StopAtBoundary as stop:  # a signal: checkpoint saved at the rollout boundary
                stopped_at = stop.checkpoint
            finally:
                clock.stop()
        if wall_cb.hit:
            meta["stopped_at_wall_limit"] = {"max_wall_time_s": float(run.max_wall_time_s),
                                             "timesteps": int(model.num_timesteps)}
        seg = {"start_timesteps": start_steps, "end_timesteps": int(model.num_timesteps),
               "wall_time_s": time.time() - t0, "started": _dt.datetime.fromtimestamp(t0, _dt.timezone.utc).isoformat(timespec="seconds")}
        finished = int(model.num_timesteps) >= target or wall_cb.hit
        if stopped_at is not None or (stopper.requested and not finished):
            ckpt = stopped_at or ck.save_checkpoint(model, run_dir, extra(), keep=keep)
            meta["status"] = "interrupted"
            seg["stopped_by_signal"] = int(stopper.signum)
            seg["checkpoint"] = ckpt.name
            code = stopper.exit_code
        else:
            ck.save_checkpoint(model, run_dir, extra(), keep=keep)
            save_model_files(model, run_dir, "model.zip", spec, cfg, algo)
            display.phase("final evaluation")
            final = evaluator(model)
            meta["final_eval"] = final
            meta["final_vs_base"] = comparison(final, base_evaluation(spec, run, evaluator))
            meta["status"] = "done"
            code = 0
        seg["steps_per_s"] = (seg["end_timesteps"] - start_steps) / max(seg["wall_time_s"], 1e-9)
        seg["learn_s"] = learn_s = clock.seconds()  # learn() minus its periodic evaluations
        seg["fps"] = (seg["end_timesteps"] - start_steps) / learn_s if learn_s > 0 else None
        seg["vec"] = vec
        if vec == "native":
            seg["vec_backend"] = getattr(venv, "vec_backend", None)  # native, or sync where an id has no vector env
        meta["segments"].append(seg)
        meta["fps"] = _run_fps(meta["segments"])
        meta["timesteps"] = int(model.num_timesteps)
        meta["wall_time_s"] = elapsed_before + seg["wall_time_s"]
        meta["finished"] = _now()
        ck.atomic_write_json(run_dir / "run.json", meta)
        return code
    finally:
        display.close()
        stopper.restore()
        venv.close()


def _run_fps(segments: list[dict[str, Any]]) -> float | None:
    """``fps`` of run.json: agent steps per second of ``learn`` over all segments (each
    segment's steps over its ``learn_s``, the seconds of ``learn`` outside the periodic
    evaluations; see :class:`train.callbacks.LearnClock`)."""
    steps = sum(int(s["end_timesteps"]) - int(s["start_timesteps"]) for s in segments if s.get("learn_s"))
    secs = sum(float(s["learn_s"]) for s in segments if s.get("learn_s"))
    return steps / secs if secs > 0 else None

