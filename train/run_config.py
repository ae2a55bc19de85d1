"""The typed run configuration: the run keys of a resolved config (:data:`train.config.RUN_KEYS`)
as a frozen dataclass, read once at the boundary (:meth:`RunConfig.of`).

config.yml and run.json keep the plain mapping (the resolved config is written as it was
resolved); the code that builds envs, evaluators and models reads the typed fields. A key
absent from the mapping takes the field's default, which is the value smc-train has always
used for an absent key (e.g. ``rescale_action`` and ``base_action_in_obs`` true, ``policy``
``MlpPolicy``, ``noise_std`` 0.1; None where the code falls back on its own default such as
``train_seed_range`` [0, 900) or ``eval_episodes`` 10); a key given as null stays None.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class RunConfig:
    """The run keys of a resolved config (see :mod:`train.config` for their meaning)."""

    n_timesteps: int | None = None
    n_envs: int | None = None
    policy: str | None = "MlpPolicy"
    normalize: bool | dict[str, Any] | None = None
    env_kwargs: dict[str, Any] | None = None
    eval_env_kwargs: dict[str, Any] | None = None
    train_scenarios: list[str] | None = None
    eval_scenarios: list[str] | None = None
    eval_seeds: list[int] | None = None
    eval_episodes: int | None = None
    chatter_coef: float | None = None
    rescale_action: bool | None = True
    train_seed_range: list[int] | None = None
    noise_type: str | None = None
    noise_std: float | None = 0.1
    obs_indices: list[int] | None = None
    abs_error_coef: float | None = None
    abs_error_scale: float | None = None
    termination_penalty: float | None = None
    action_coef: float | None = None
    train_variants: list[dict[str, Any] | None] | None = None
    max_wall_time_s: float | None = None
    warm_start: dict[str, Any] | None = None
    base_action_in_obs: bool | None = True
    select_by: str | None = None
    action_repeat: int | None = None  # absent/null: 1 (train.shaping.action_repeat_of)

    @classmethod
    def of(cls, run: RunConfig | Mapping[str, Any]) -> RunConfig:
        """The typed run keys of ``run``: a :class:`RunConfig` as it is, or a mapping (the run
        keys of :func:`train.config.split_config`, or a whole resolved config: its algorithm
        keywords are not run keys and are left out)."""
        if isinstance(run, RunConfig):
            return run
        return cls(**{k: run[k] for k in FIELDS if k in run})

    def replace(self, **changes: Any) -> RunConfig:
        return dataclasses.replace(self, **changes)

    # read-only mapping access, for callers that still read the run keys by name
    def __getitem__(self, key: str) -> Any:
        if key not in FIELDS:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default: Any = None) -> Any:
        return getattr(self, key) if key in FIELDS else default


FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RunConfig))
