"""Controllers: one paper controller per file, a registry, the SB3 adapter.

``agents.make_policy(name, env, **gains)`` builds any registered policy ("cartpole/tsmc",
"qtr/lfntsm_eso", ...) for a single env or, given a vector env, its batched form. Every
policy has ``reset(indices=None)`` and ``act(obs) -> action``.

``agents.load_run(run_dir, env)`` turns an ``smc-train`` run folder (or an SB3 zip with its
plain-JSON sidecar) into such a policy on the plain env, loading the weights without running
code (:mod:`agents.runs`).

``agents.residual_envs.make_residual_env`` is the entry point of the ``smc_gym/...Residual-v0``
ids (registered by smc_gym as a string): it builds the base policy and wraps the plain env in
:class:`smc_gym.wrappers.ResidualSMC`.
"""

from agents.base import ComponentPolicy, Policy
from agents.registry import list_policies, make_policy, register_policy, register_source
from agents.runs import load_run
from agents.sb3_adapter import SB3Predictor

# the shipped learned policies ("<plant>/residual", "<plant>/rl") join the registry here, not by
# an import in agents.registry: agents.learned builds its residual's base with
# agents.registry.make_policy, so the registry importing it would close an import circle
try:
    from agents.learned import shipped_policies as _shipped_policies
except ModuleNotFoundError as _exc:  # a tree without agents/learned.py: scripted policies only
    if not (_exc.name and _exc.name.startswith("agents.learned")):
        raise
else:
    register_source(_shipped_policies)

__all__ = ["ComponentPolicy", "Policy", "SB3Predictor", "list_policies", "load_run", "make_policy", "register_policy",
           "register_source"]
