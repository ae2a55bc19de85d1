"""SB3 training of residual-SMC, pure-RL and multi-agent residual policies (``smc-train``).

Library code, one concern per module: :mod:`train.runner` (a training segment: new run,
resume), :mod:`train.targets` (what ``--env`` trains; the table of training targets, each
building its vec env and its evaluator), :mod:`train.envs` (one env of a run, the training
mixture and sub-envs), :mod:`train.shaping` (the training wrappers: seed range, scenario
mixture, observation selection, reward terms), :mod:`train.evaluation` (the periodic
evaluation, on :mod:`smc_gym.metrics`), :mod:`train.callbacks`, :mod:`train.model`,
:mod:`train.artifacts` (model files, statistics, sidecars), :mod:`train.metadata`,
:mod:`train.export` (shipping a run), :mod:`train.run_config` (the typed run keys),
:mod:`train.config` (YAML hyperparameters keyed by env id), :mod:`train.checkpoint` (atomic
checkpoints; :mod:`train.safe_io` its safe file formats, :mod:`train.signals` the signal
handling) and :mod:`train.multiagent` (parameter-shared USV followers); :mod:`train.cli` is
the thin command line; :mod:`train.validate` (with :mod:`train.checks`) checks its flags and
configs before a run starts. :func:`train.make_env` (:mod:`train.run_env`) rebuilds a run
folder's env (``train.obs_normalizer``: its saved observation statistics). The shipped-policy
acceptance grid is :mod:`eval.acceptance`.
"""

__all__ = ["make_env", "obs_normalizer"]


def __getattr__(name: str):
    # lazy: ``import train`` (and ``python -m train --help``) stays free of gym/torch imports
    if name in ("make_env", "obs_normalizer"):
        from train import run_env

        return getattr(run_env, name)
    raise AttributeError(f"module 'train' has no attribute {name!r}")
