"""Run one policy per agent over the USV parallel env and collect per-agent trajectories.

``run_parallel(env, policies, seed)`` with ``policies`` a dict ``{agent: policy}``, a
:class:`~agents.usv.common.PerAgentPolicy`, or a registered name (``"usv/asofntsmc"``: one
controller per follower). Samples follow the project's trajectory convention: index k of
``t``, ``states``, ``references``, ``formation_errors``, ``observations``, ``disturbances``
is t_k (k = 0..K), index k of ``actions``, ``controls``, ``rewards`` the step over
[t_k, t_(k+1)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class AgentTrajectory:
    """One follower's record; arrays as in the module docstring (physical units of the env card)."""

    states: np.ndarray  # (K+1, 6) eta, nu
    references: np.ndarray  # (K+1, 3) eta_L + E_iL
    formation_errors: np.ndarray  # (K+1, 3) z_i
    observations: np.ndarray  # (K+1, n_obs)
    disturbances: np.ndarray  # (K+1, 6) tau_w, Deltad
    actions: np.ndarray  # (K, 3) as given by the policy
    controls: np.ndarray  # (K, 3) applied (clipped) body-frame tau
    rewards: np.ndarray  # (K,)


@dataclass
class MultiTrajectory:
    t: np.ndarray  # (K+1,) s
    agents: dict[str, AgentTrajectory]
    leader: np.ndarray  # (K+1, 3) eta_L
    diverged: bool = False
    truncated: bool = False
    seed: int | None = None
    extras: dict = field(default_factory=dict)

    def __getitem__(self, agent: str) -> AgentTrajectory:
        return self.agents[agent]


def run_parallel(
    env: Any, policies: Any, seed: int | None = None, max_steps: int | None = None, record_policy_state: bool = False
) -> MultiTrajectory:
    """Roll out one episode; stops at truncation, termination or ``max_steps``.

    ``record_policy_state``: also keep each policy's internal ``state`` list after every
    step in ``extras["policy_states"][agent]`` (an array (K, n_state)), e.g. adaptive gains.
    """
    if isinstance(policies, str):
        from agents.registry import make_policy

        policies = {a: make_policy(policies, env, agent=a) for a in env.possible_agents}
    elif hasattr(policies, "policies") and isinstance(policies.policies, dict):
        policies = policies.policies
    missing = [a for a in env.possible_agents if a not in policies]
    if missing:
        raise ValueError(f"run_parallel: no policy for agent(s) {missing}; agents: {list(env.possible_agents)}")
    for p in policies.values():
        p.reset()
    obs, infos = env.reset(seed=seed)
    rec: dict[str, dict[str, list]] = {
        a: {"s": [], "r": [], "z": [], "o": [], "d": [], "a": [], "u": [], "w": []} for a in env.possible_agents
    }
    ts, lead = [], []
    pstates: dict[str, list] = {a: [] for a in env.possible_agents}

    def record(obs, infos):
        a0 = env.possible_agents[0]
        ts.append(infos[a0]["t"])
        lead.append(infos[a0]["reference"] - np.asarray(env.nominal.offsets[0]))
        for a in env.possible_agents:
            r, inf = rec[a], infos[a]
            r["s"].append(inf["state"])
            r["r"].append(inf["reference"])
            r["z"].append(inf["formation_error"])
            r["o"].append(obs[a])
            r["d"].append(inf["disturbance"])

    record(obs, infos)
    diverged = truncated = False
    k = 0
    while env.agents and (max_steps is None or k < max_steps):
        actions = {a: policies[a].act(obs[a]) for a in env.agents}
        obs, rew, terms, truncs, infos = env.step(actions)
        for a in env.possible_agents:
            rec[a]["a"].append(np.asarray(actions[a], dtype=np.float64))
            rec[a]["u"].append(infos[a]["control"])
            rec[a]["w"].append(rew[a])
            if record_policy_state:
                pstates[a].append([float(v) for v in getattr(policies[a], "state", [])])
        k += 1
        if any(inf.get("diverged", False) for inf in infos.values()):
            diverged = True
            break
        record(obs, infos)
        truncated = any(truncs.values())
    agents = {
        a: AgentTrajectory(
            np.array(r["s"]), np.array(r["r"]), np.array(r["z"]), np.array(r["o"]), np.array(r["d"]),
            np.array(r["a"]).reshape(-1, 3), np.array(r["u"]).reshape(-1, 3), np.array(r["w"], dtype=np.float64),
        )
        for a, r in rec.items()
    }
    extras = {"policy_states": {a: np.array(v) for a, v in pstates.items()}} if record_policy_state else {}
    return MultiTrajectory(np.array(ts), agents, np.array(lead), diverged, truncated, seed, extras)
