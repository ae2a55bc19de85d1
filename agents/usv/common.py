"""What every USV follower controller shares: observation parsing, the nominal model, stacking.

One controller instance per follower (docs/usv.md#policy-interface-and-residual). It reads only its
own observation (own state, its in-neighbours' slots, the leader's broadcast jerk, t), the nominal
model and the graph facts in ``env.nominal`` and ``env.dt``. ``build(env, agent=...)`` gives the
agent's controller for the parallel env; without ``agent``:

* on the single-agent view (``smc_gym/USVFormation-v0``) a :class:`StackedPolicy` running one
  controller per follower on the concatenated observation, returning the stacked action;
* on the parallel env a :class:`PerAgentPolicy` mapping an observation dict to an action dict.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from agents.base import ComponentPolicy, env_facts
from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.envs.usv_task import OWN, SLOT  # the observation layout, defined once by the env
from smc_gym.errors import check_keys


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
    slots = [(present, is_leader, w, P, V, A)] for its ``n_slots`` slots, jerk_L at ``j_idx``.
    Vectors are 3-tuples (numba keeps tuples on the stack when it compiles a law)."""
    slots = []
    for k in range(n_slots):
        b = OWN + SLOT * k
        slots.append((o[b], o[b + 1], o[b + 2], (o[b + 3], o[b + 4], o[b + 5]), (o[b + 6], o[b + 7], o[b + 8]),
                      (o[b + 9], o[b + 10], o[b + 11])))
    return (o[0], o[1], o[2]), (o[3], o[4], o[5]), (o[6], o[7], o[8]), slots, (o[j_idx], o[j_idx + 1], o[j_idx + 2])


def generalized_errors(eta, etad, a, slots):
    """z, zdot, zddot (docs/usv.md#graph-and-formation-errors) and SA = sum_j w_ij a_j, as
    3-tuples."""
    z0, z1, z2 = eta[0], eta[1], eta[2]
    v0, v1, v2 = etad[0], etad[1], etad[2]
    s0 = s1 = s2 = 0.0 * eta[0]
    for _, _, w, P, V, A in slots:
        z0, z1, z2 = z0 - w * P[0], z1 - w * P[1], z2 - w * P[2]
        v0, v1, v2 = v0 - w * V[0], v1 - w * V[1], v2 - w * V[2]
        s0, s1, s2 = s0 + w * A[0], s1 + w * A[1], s2 + w * A[2]
    return (z0, z1, z2), (v0, v1, v2), (a[0] - s0, a[1] - s1, a[2] - s2), (s0, s1, s2)


class USVPolicy(ComponentPolicy):
    """Base of the follower controllers: one instance per agent.

    It owns no law and so no compiled kernel: a subclass whose law runs compiled declares it
    (``kernel_law``, e.g. :class:`agents.usv.asofntsmc.ASOFNTSMC`) and builds it from the
    plant's compiled pieces in :mod:`agents.usv.kernel`, which imports this module, never the
    other way round.
    """

    gains_cls: type = object
    # (StackedPolicy, row) while a stacked compiled call holds this follower's states (its row)
    _stack: tuple | None = None

    @property
    def state(self):
        """The internal states: a list of floats, or the stacked call's row of one array."""
        s = self._stack
        return self._state if s is None else s[0]._S[s[1]]

    @state.setter
    def state(self, value) -> None:
        if self._stack is not None:  # replaced from outside (reset, own act): every row leaves the stack
            self._stack[0]._release()
        self._state = value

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

    def stacked_kernel(self):
        """The compiled law of all followers of one env in one call, ``(obs (n n_obs,), S (n,
        n_state)) -> (u (n 3,), S')``, with this policy's gains and model, or None (this base
        owns no law; a class with a ``kernel_law`` builds it from :mod:`agents.usv.kernel`)."""
        return None


_PENDING = object()  # StackedPolicy._kernel before act() has looked


class StackedPolicy:
    """One controller per follower on the single-agent view's concatenated observation.

    On one env with numba installed (:func:`smc_gym.jit.enabled`) and followers of one class
    that owns a compiled law with the same gains, the followers' laws run in one compiled call
    (:meth:`USVPolicy.stacked_kernel`), in follower order: the same floats as one call each. The
    followers' ``state`` are then read as the rows of that call's one state array; a follower's
    state replaced from outside (its ``reset``, its own ``act``) hands every follower its row
    back, and the next step stacks them again.
    """

    _kernel = _PENDING  # _stacked() replaces it per instance
    _S = None  # (n, n_state): the followers' states while the compiled call holds them

    def __init__(self, env: Any, policies: list) -> None:
        self.policies = policies
        self.num_envs = policies[0].num_envs
        self.n_obs = policies[0].nominal.obs_size
        self.name = policies[0].name
        self.dt = policies[0].dt
        self.nominal = policies[0].nominal
        self._shape = (self.n_obs * len(policies),)

    def reset(self, indices: Any = None) -> None:
        for p in self.policies:
            p.reset(indices)

    def _stacked(self):
        """The compiled call of all followers, or None (see the class docstring)."""
        self._kernel = None
        first = self.policies[0]
        if self.num_envs is None and first.kernel_law is not None and jit.enabled():
            same = all(type(p) is type(first) and p.gains == first.gains for p in self.policies)
            if same and all(p.kernel_args() == first.kernel_args() for p in self.policies[1:]):
                self._kernel = first.stacked_kernel()
        return self._kernel

    def _release(self) -> None:
        """Hand each follower its row of the stacked states back as its own ``state``."""
        S, self._S = self._S, None
        for i, p in enumerate(self.policies):
            if p._stack is not None:
                p._stack = None
                p._state = S[i]

    def act(self, obs: np.ndarray) -> np.ndarray:
        kernel = self._kernel if self._kernel is not _PENDING else self._stacked()
        if kernel is not None:
            o = np.ascontiguousarray(obs, dtype=np.float64)
            if o.shape != self._shape:
                raise ValueError(f"{self.name}: expected the followers' stacked observation of shape {self._shape}, "
                                 f"got shape {o.shape}")
            S = self._S
            if S is None:  # the followers' own states (after a reset): stacked into one array
                S = np.array([p.state for p in self.policies], dtype=np.float64)
                for i, p in enumerate(self.policies):
                    p._stack = (self, i)
            u, self._S = kernel(o, S)
            return u
        o = np.asarray(obs, dtype=np.float64)
        n = self.n_obs
        return np.concatenate([p.act(o[..., i * n:(i + 1) * n]) for i, p in enumerate(self.policies)], axis=-1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)

    def __getstate__(self) -> dict:
        # the compiled call is not picklable: dropped, act() rebuilds it
        state = self.__dict__.copy()
        state.pop("_kernel", None)
        return state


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
