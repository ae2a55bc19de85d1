"""Safe loading of user Stable-Baselines3 checkpoints (``.zip``): loading never runs code.

A thin re-export: the implementation lives in ``agents`` (``eval`` may import ``agents``,
never the reverse):

* :mod:`agents.checkpoint`: the bounded reader (file, zip members, JSON), the plain-JSON
  sidecar ``<zip>.json`` (its keys and their types are documented there), the spec;
* :mod:`agents.sb3_net`: the one SB3 network rebuild and the one activation table;
* :mod:`agents.runs`: the policy on the plain env, ``--policy NAME=PATH[:ENV_ID]`` entries
  (PATH a zip or an ``smc-train`` run folder), :func:`agents.load_run`.
"""

from __future__ import annotations

from agents.checkpoint import (  # noqa: F401
    ALGOS,
    MAX_DATA_BYTES,
    MAX_FILE_BYTES,
    MAX_JSON_DEPTH,
    MAX_SIDECAR_BYTES,
    MAX_WEIGHTS_BYTES,
    MAX_ZIP_ENTRIES,
    SIDECAR_KEYS,
    CheckpointSpec,
    UnsafeCheckpointError,
    check_sidecar,
    file_sha256,
    load_json,
    read_checkpoint,
    read_sidecar,
    resolve_spec,
    sidecar_path,
)
from agents.runs import (  # noqa: F401
    CheckpointPolicy,
    UserEntry,
    agent_spaces,
    build_network,
    build_policy,
    load_run,
    parse_policy_arg,
    resolve_user_entry,
    run_checkpoint,
)
from agents.sb3_net import ACTIVATIONS, activation_class, infer_algo, infer_net_arch, rebuild_policy  # noqa: F401

MAX_MEMBER_BYTES = MAX_WEIGHTS_BYTES  # the former name of the weights limit
