"""``smc-train``: SB3 training of residual-SMC, pure-RL and multi-agent residual policies.

Examples::

    smc-train --env smc_gym/CartPoleResidual-v0 --algo ppo --timesteps 300000 --seed 0
    smc-train --env smc_gym/CartPole-v0 --algo sac --timesteps 50000 --set learning_rate=1e-3
    smc-train --env usv_formation_v0 --algo ppo --timesteps 200000
    smc-train --resume runs/CartPoleResidual-v0-ppo-s0-20261213-101500
    smc-train sweep sweep.yml --backend ray      # a grid of runs, one run folder per trial

A residual id trains a correction to its base SMC (``--base`` picks another registered
controller); a plain id trains pure RL; ``usv_formation_v0`` trains one parameter-shared
residual policy over all USV followers. Training episodes use seeds from range(0, 900);
evaluation uses the fixed seeds 900.. (see :mod:`train.runner`). Exit status: 0 when done,
128 + signal number after SIGINT/SIGTERM (a checkpoint was saved: resume with ``--resume``),
2 for a bad flag or hyperparameter (one line ``smc-train: error: ...``, nothing trained, no run
folder made; see :mod:`train.validate`).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field

from smc_gym._cli import field_docs as _field_docs

USAGE = __doc__


@dataclass
class TrainArgs:
    """Arguments of ``smc-train`` (each field is one ``--flag``)."""

    env: str | None = None
    """Env id: a residual id (``smc_gym/CartPoleResidual-v0``), a plain id (pure RL) or ``usv_formation_v0``."""
    base: str | None = None
    """Base controller of residual training (registered name, e.g. ``cartpole/gftsmc``); default: the residual id's."""
    algo: str = "ppo"
    """Algorithm: ppo, sac or td3."""
    timesteps: int | None = None
    """Total training timesteps (agent steps); default: ``n_timesteps`` of the config."""
    seed: int = 0
    """Run seed (model init, per-env episode-seed generators)."""
    config: str | None = None
    """Extra YAML hyperparameters (same layout as train/hyperparams/<algo>.yml, or a flat mapping)."""
    set: list[str] = field(default_factory=list)
    """Override one hyperparameter: ``key=value`` (YAML value; dotted keys for nested mappings); repeatable."""
    out: str | None = None
    """Run folder; default ``runs/<env>-<algo>-s<seed>-<time>``."""
    n_envs: int | None = None
    """Training envs (with --vec native: the batch size; for usv_formation_v0 the number of formations);
    default: ``n_envs`` of the config."""
    vec: str | None = None
    """Vector env: native (one batched env of n_envs envs, train.native), dummy (SB3's DummyVecEnv of single
    envs, in-process) or subproc (one process per env); default: native for smc_gym ids and usv_formation_v0
    from 16 envs per training-mixture member (where it is measured faster), else dummy."""
    eval_freq: int = 50_000
    """Evaluate every this many timesteps on the fixed evaluation seeds (0: only at the end)."""
    checkpoint_freq: int = 50_000
    """Checkpoint every this many timesteps (0: only at the end / on signal)."""
    keep_checkpoints: int = 2
    """Checkpoints kept: the newest N (0: every one, for learning curves)."""
    resume: str | None = None
    """Continue this run folder from its last checkpoint until its requested total (no other flag needed;
    ``--timesteps`` with it sets a new total, recorded in the run)."""
    threads: int = 1
    """torch threads (keep 1 on a shared 2-core machine)."""
    progress: bool = True
    """Show a progress bar (tqdm + rich)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="smc-train", description=USAGE.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=USAGE.split("\n\n", 1)[1])
    docs = _field_docs(TrainArgs)
    for f in dataclasses.fields(TrainArgs):
        flag = "--" + f.name.replace("_", "-")
        h = docs.get(f.name, "")
        if f.name == "set":
            p.add_argument(flag, dest="set", action="append", default=[], metavar="KEY=VALUE", help=h)
        elif f.name == "progress":
            p.add_argument("--no-progress", dest="progress", action="store_false", help="do not show a progress bar")
        elif f.name == "algo":
            p.add_argument(flag, choices=("ppo", "sac", "td3"), default=f.default, help=h)
        elif f.name == "vec":
            p.add_argument(flag, choices=("native", "dummy", "subproc"), default=f.default, help=h)
        else:
            typ = int if f.type in ("int", "int | None") else str
            p.add_argument(flag, type=typ, default=f.default, help=h)
    return p


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    ns = build_parser().parse_args(argv)
    args = TrainArgs(**vars(ns))
    if args.resume is None and not args.env:
        build_parser().error("--env is required (or --resume RUN_DIR)")
    return args
