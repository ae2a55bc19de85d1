"""SB3 training of residual-SMC, pure-RL and multi-agent residual policies (``smc-train``).

Library code lives in :mod:`train.runner` (envs, model, callbacks, run folder),
:mod:`train.config` (YAML hyperparameters keyed by env id), :mod:`train.checkpoint` (atomic
checkpoints, signal handling) and :mod:`train.multiagent` (parameter-shared USV followers);
:mod:`train.cli` is the thin command line.
"""
