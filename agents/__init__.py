"""Controllers: one paper controller per file, a registry, the SB3 adapter.

``agents.make_policy(name, env, **gains)`` builds any registered policy ("cartpole/tsmc",
"qtr/lfntsm_eso", ...) for a single env or, given a vector env, its batched form. Every
policy has ``reset(indices=None)`` and ``act(obs) -> action``.

``agents.load_run(run_dir, env)`` turns an ``smc-train`` run folder (or an SB3 zip with its
plain-JSON sidecar) into such a policy on the plain env, loading the weights without running
code (:mod:`agents.runs`).
"""

from agents.base import ComponentPolicy, Policy
from agents.registry import list_policies, make_policy, register_policy
from agents.runs import load_run
from agents.sb3_adapter import SB3Predictor

__all__ = ["ComponentPolicy", "Policy", "SB3Predictor", "list_policies", "load_run", "make_policy", "register_policy"]
