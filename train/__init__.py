"""SB3 training of residual-SMC, pure-RL and multi-agent residual policies (``smc-train``).

Library code lives in :mod:`train.runner` (envs, model, callbacks, run folder),
:mod:`train.config` (YAML hyperparameters keyed by env id), :mod:`train.checkpoint` (atomic
checkpoints, signal handling) and :mod:`train.multiagent` (parameter-shared USV followers);
:mod:`train.cli` is the thin command line; :mod:`train.validate` checks its flags and configs
before a run starts. :func:`train.make_env` (:mod:`train.run_env`) rebuilds a run folder's env
(``train.obs_normalizer``: its saved observation statistics).
"""

__all__ = ["make_env", "obs_normalizer"]


def __getattr__(name: str):
    # lazy: ``import train`` (and ``python -m train --help``) stays free of gym/torch imports
    if name in ("make_env", "obs_normalizer"):
        from train import run_env

        return getattr(run_env, name)
    raise AttributeError(f"module 'train' has no attribute {name!r}")
