"""The single-agent envs of a run: one env of a (scenario, run config) with its shaping
wrappers, the training mixture (scenarios x variants), and the training sub-env factory
(seed range, monitor, episode recorder)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from smc_gym.errors import ConfigError
from train import checkpoint as ck
from train.run_config import RunConfig
from train.shaping import (
    AbsErrorPenalty,
    ActionPenalty,
    ActionRepeat,
    ChatterPenalty,
    ObsSelect,
    ScenarioMixture,
    SeedRange,
    TerminationPenalty,
    action_repeat_of,
)

# Default randomised training scenarios per plant (used when the config names none and they exist).
TRAIN_SCENARIOS: dict[str, tuple[str, ...]] = {
    "cartpole": ("cartpole_paper_case1_train", "cartpole_paper_case2_train"),
    "qtr": ("qtr_train",),
    "hover": ("hover_train",),
    "usv": ("usv_train",),
}



def default_train_scenarios(plant: str) -> list[str] | None:
    from smc_gym.scenarios import list_scenarios

    try:
        have = set(list_scenarios(plant))
    except ModuleNotFoundError:
        return None
    names = [s for s in TRAIN_SCENARIOS.get(plant, ()) if s in have]
    return names or None


def make_single_env(spec: dict[str, Any], scenario: str | None, run: RunConfig | Mapping[str, Any],
                    training: bool) -> gym.Env:
    """One env of the run (no seed/monitor wrappers): the residual or plain id with its scenario
    (``run``: a :class:`RunConfig`, or a mapping with the run keys); pure RL with
    ``action_repeat`` > 1 holds each agent action for that many control steps
    (:class:`train.shaping.ActionRepeat`, innermost: the shaping terms see agent steps, as on a
    residual id with its ``agent_period``). A residual id ignores the key here (its own
    ``agent_period`` holds the action; the base SMC of a pure-RL run is evaluated that way);
    a residual run that sets it is refused by :meth:`train.targets.SingleAgentTarget.make_env`."""
    repeat = action_repeat_of(run) if spec["kind"] == "rl" else 1
    run = RunConfig.of(run)
    kw = dict(run.env_kwargs or {})
    if scenario is not None:
        kw["scenario"] = scenario
    if spec["kind"] == "residual":
        env = gym.make(spec["env_id"], base=spec["base"], base_action_in_obs=bool(run.base_action_in_obs), **kw)
    else:
        env = gym.make(spec["env_id"], **kw)
        if run.rescale_action and isinstance(env.action_space, gym.spaces.Box):
            env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
        if repeat > 1:
            env = ActionRepeat(env, repeat)
    if training and float(run.chatter_coef or 0.0) > 0:
        env = ChatterPenalty(env, float(run.chatter_coef))
    if training and float(run.abs_error_coef or 0.0) > 0:
        env = AbsErrorPenalty(env, float(run.abs_error_coef), float(run.abs_error_scale or 1.0))
    if training and float(run.action_coef or 0.0) > 0:
        env = ActionPenalty(env, float(run.action_coef))
    if training and float(run.termination_penalty or 0.0) > 0:
        env = TerminationPenalty(env, float(run.termination_penalty))
    if run.obs_indices is not None:
        env = ObsSelect(env, list(run.obs_indices))
    return env


def _ignore_signals() -> None:
    """Sub-process workers leave SIGINT/SIGTERM to the trainer (which checkpoints, then closes them)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def train_mixture(run: RunConfig | Mapping[str, Any]) -> list[tuple[str | None, RunConfig]]:
    """(scenario, run config) of every member of the training mixture: each of
    ``train_scenarios`` crossed with each of ``train_variants`` (env-kwarg overrides merged over
    ``env_kwargs``, e.g. ``{inertia_scale: 0.82}``), so training covers settings a scenario's own
    randomisation does not reach. One member is drawn per episode (from its seed)."""
    run = RunConfig.of(run)
    scen = run.train_scenarios or [None]
    variants = run.train_variants or [None]
    if not isinstance(variants, list) or not all(v is None or isinstance(v, dict) for v in variants):
        raise ConfigError(f"train_variants must be a list of env-kwarg mappings, got {variants!r}")
    out = []
    for s in scen:
        for v in variants:
            out.append((s, run if not v else run.replace(env_kwargs={**(run.env_kwargs or {}), **v})))
    return out


def train_env_fn(spec: dict[str, Any], run: RunConfig | Mapping[str, Any], rank: int, seed: int,
                 in_subprocess: bool) -> Callable[[], gym.Env]:
    run = RunConfig.of(run)

    def _make() -> gym.Env:
        if in_subprocess:
            _ignore_signals()
            import torch

            torch.set_num_threads(1)
        from stable_baselines3.common.monitor import Monitor

        import smc_gym  # noqa: F401 - registers the ids in a fresh worker

        envs = [make_single_env(spec, s, r, training=True) for s, r in train_mixture(run)]
        env = envs[0] if len(envs) == 1 else ScenarioMixture(envs)
        lo, hi = run.train_seed_range or (0, 900)
        env = SeedRange(env, int(lo), int(hi), seed=np.random.SeedSequence([seed, rank]).generate_state(1)[0])
        # outermost: records the episode so that a checkpoint can put the env back mid-episode
        return ck.EpisodeRecorder(Monitor(env))

    return _make

