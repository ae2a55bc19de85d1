"""What every USV follower controller shares: observation parsing, the nominal model, stacking.

One controller instance per follower (spec 6.4). It reads only its own observation (own
state, its in-neighbours' slots, the leader's broadcast jerk, t), the nominal model and the
graph facts in ``env.nominal`` and ``env.dt``. ``build(env, agent=...)`` gives the agent's
controller for the parallel env; without ``agent``:

* on the single-agent view (``smc_gym/USVFormation-v0``) a :class:`StackedPolicy` running one
  controller per follower on the concatenated observation, returning the stacked action;
* on the parallel env a :class:`PerAgentPolicy` mapping an observation dict to an action dict.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from agents.base import ComponentPolicy, env_facts
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.errors import check_keys

OWN = 9
SLOT = 12


def _usv_nominal(env: Any):
    from smc_gym.envs.usv_formation import USVNominal

    nominal, dt, num_envs, base = env_facts(env)
    if not isinstance(nominal, USVNominal):
        raise TypeError(f"USV controllers need an smc_gym USV formation env, got nominal {nominal!r}")
    return nominal, dt, num_envs, base


def is_parallel(env: Any) -> bool:
    return callable(getattr(env, "action_space", None)) and hasattr(env, "possible_agents")


# ----------------------------------------------------- pure pieces shared by the follower laws
def parse(o, n_slots: int, j_idx: int):
    """(eta, etadot, a, slots, jerk_L) of one agent's observation (layout of the env card):
    slots = [(present, is_leader, w, P, V, A)] for its ``n_slots`` slots, jerk_L at ``j_idx``."""
    eta, etad, a = o[0:3], o[3:6], o[6:9]
    slots = []
    for k in range(n_slots):
        b = OWN + SLOT * k
        slots.append((o[b], o[b + 1], o[b + 2], o[b + 3:b + 6], o[b + 6:b + 9], o[b + 9:b + 12]))
    return eta, etad, a, slots, o[j_idx:j_idx + 3]


def generalized_errors(eta, etad, a, slots):
    """z, zdot, zddot (spec 2) and SA = sum_j w_ij a_j."""
    z, zd, sa = list(eta), list(etad), [0.0 * eta[0]] * 3
    for _, _, w, P, V, A in slots:
        z = [z[c] - w * P[c] for c in range(3)]
        zd = [zd[c] - w * V[c] for c in range(3)]
        sa = [sa[c] + w * A[c] for c in range(3)]
    zdd = [a[c] - sa[c] for c in range(3)]
    return z, zd, zdd, sa


class USVPolicy(ComponentPolicy):
    """Base of the follower controllers: one instance per agent."""

    gains_cls: type = object

    @classmethod
    def build(cls, env: Any, agent: str | None = None, **kwargs: Any):
        allowed = [f.name for f in dataclasses.fields(cls.gains_cls)]
        check_keys(kwargs, allowed + ["agent"], f"make_policy({cls.name!r})")
        gains = cls.gains_cls(**kwargs)
        nominal = _usv_nominal(env)[0]
        if agent is not None:
            return cls(env, gains, agent)
        if is_parallel(env):
            return PerAgentPolicy({a: cls(env, gains, a) for a in nominal.agents})
        return StackedPolicy(env, [cls(env, gains, a) for a in nominal.agents])

    def __init__(self, env: Any, gains: Any, agent: str | None = None) -> None:
        # ComponentPolicy.__init__ reads env.action_space as an attribute; a parallel env has
        # one space per agent, so the facts are set here.
        self.nominal, self.dt, self.num_envs, self._env = _usv_nominal(env)
        if agent is None:
            agent = self.nominal.agents[0]
        self.agent = agent
        self.index = self.nominal.index(agent)
        self.gains = gains
        self.xp = SCALAR if self.num_envs is None else ARRAY
        self.p = self.nominal.params
        self.tau_max = self.nominal.tau_max
        self.n_slots = self.nominal.max_in_degree
        self.j_idx = self.nominal.jerk_index
        self.state: list = []
        self.reset()

    # a kernel_law's arguments: f(o, st, gains, vessel, dt, tau_max, n_slots, j_idx, xp)
    def kernel_env(self) -> dict:
        from agents.usv import kernel

        return kernel.env()

    def kernel_args(self) -> tuple:
        from agents.usv import kernel

        return kernel.args(self)

    def reset(self, indices: Any = None) -> None:
        """Reset all internal states, or those of the selected envs of a batch.

        Batched states can be views of the last observation (ASOFNTSMC keeps the slots' a_j
        rows as the next step's a_j,prev): they are copied before selected entries are
        overwritten, so resetting after an autoreset never writes into the caller's array.
        """
        if indices is not None and self.num_envs is not None and self.state:
            self.state = [np.array(c, dtype=np.float64) for c in self.state]
        super().reset(indices)

    # ------------------------------------------------------------ observation parsing
    def parse(self, o):
        """:func:`parse` with this agent's layout."""
        return parse(o, self.n_slots, self.j_idx)

    generalized_errors = staticmethod(generalized_errors)


class StackedPolicy:
    """One controller per follower on the single-agent view's concatenated observation."""

    def __init__(self, env: Any, policies: list) -> None:
        self.policies = policies
        self.num_envs = policies[0].num_envs
        self.n_obs = policies[0].nominal.obs_size
        self.name = policies[0].name
        self.dt = policies[0].dt
        self.nominal = policies[0].nominal

    def reset(self, indices: Any = None) -> None:
        for p in self.policies:
            p.reset(indices)

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)
        n = self.n_obs
        return np.concatenate([p.act(o[..., i * n:(i + 1) * n]) for i, p in enumerate(self.policies)], axis=-1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)


class PerAgentPolicy:
    """One controller per agent of the parallel env: ``act({agent: obs}) -> {agent: action}``."""

    def __init__(self, policies: dict) -> None:
        self.policies = policies

    def __getitem__(self, agent: str):
        return self.policies[agent]

    def reset(self, indices: Any = None) -> None:
        for p in self.policies.values():
            p.reset(indices)

    def act(self, obs: dict) -> dict:
        return {a: self.policies[a].act(o) for a, o in obs.items()}

    def __call__(self, obs: dict) -> dict:
        return self.act(obs)
