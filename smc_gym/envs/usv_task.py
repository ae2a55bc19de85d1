"""The USV formation task, written once: observation layout, formation error z, reward.

The plant is n followers with state ``(n, 6)`` each ``[x, y, psi, u, v, r]`` (docs/usv.md#dynamics).
The parallel env (:mod:`smc_gym.envs.usv_formation`), its single-agent view
(:mod:`smc_gym.envs.usv_single`) and the vector env (:mod:`smc_gym.envs.usv_vector`) are
views over the functions here, evaluated with a backend ``xp`` (:mod:`smc_gym.backend`):

* ``SCALAR``: every component a Python float (one env);
* ``ARRAY``: every component an ``(N,)`` array, one entry per env of a batch.

The same order of operations on both backends, so the vector env equals N single envs.

This module is also the one home of the observation-layout constants (:data:`OWN`,
:data:`SLOT`) that the controllers (``agents.usv.common``) parse with.
"""

from __future__ import annotations

from dataclasses import dataclass

from smc_gym.backend import SCALAR
from smc_gym.dynamics import usv as dyn

TAU_MAX = (2500.0, 2500.0, 1000.0)  # actuator limits |tau_u|, |tau_v| (N), |tau_r| (N m), docs/usv.md#actuator-limits-and-options, chosen
DS_RANGE = (0.0, 2.0)  # disturbance_scale="random" draws from here
Z_SCALE = (1.0, 1.0, 0.2)  # reward normalisation of z_i (m, m, rad) [C]
EFFORT_WEIGHT = 0.01  # reward weight of sum_c (tau_c / tau_max_c)^2 [C]
STATE_BOUNDS = (1e5, 1e5, 1e6, 1e3, 1e3, 1e3)  # |x_i| above this -> diverged

# observation layout (per agent), see the env card of USVFormationParallelEnv
OWN = 9  # eta_i (3), etadot_i (3), a_i (3)
SLOT = 12  # present, is_leader, w_ij, eta_j + E_ij (3), etadot_j (3), a_j (3)
TAIL = 4  # leader jerk (3), t
# per-agent info arrays and their sizes, in the order of the one buffer that holds them
INFO_ARRAYS = (("state", 6), ("reference", 3), ("formation_error", 3), ("control", 3), ("disturbance", 6),
               ("acceleration", 3))


def obs_size(d_max: int) -> int:
    """Size of one agent's observation for a graph of maximum in-degree ``d_max``."""
    return OWN + SLOT * d_max + TAIL


@dataclass(frozen=True)
class USVEpisode:
    """The episode's true parameters."""

    disturbance_scale: float  # multiplies tau_w and Deltad (-)
    deltad_mode: int  # 0 off, 1 vector, 2 diag-matrix


@dataclass(frozen=True)
class USVNominal:
    """What a follower's controller may know besides its observation (docs/usv.md#controllers).

    ``params``: the nominal vessel model (identical for every follower). ``neighbours[i]``:
    the in-neighbour nodes of follower i in slot order (0 = leader L, j = follower j), with
    the normalised weights ``weights[i]`` (w_ij = a_ij / d_i). ``offsets[i]``: E_(i+1)L.
    """

    params: dyn.USVParams
    agents: tuple[str, ...]
    adjacency: tuple[tuple[float, ...], ...]
    offsets: tuple[tuple[float, ...], ...]
    neighbours: tuple[tuple[int, ...], ...]
    weights: tuple[tuple[float, ...], ...]
    max_in_degree: int
    obs_size: int
    tau_max: tuple[float, float, float] = TAU_MAX

    @property
    def n_followers(self) -> int:
        return len(self.agents)

    def index(self, agent: str) -> int:
        if agent not in self.agents:
            raise KeyError(f"unknown agent {agent!r}; agents: {list(self.agents)}")
        return self.agents.index(agent)

    # observation indices of one agent (0-based inside its own observation)
    @staticmethod
    def slot_base(k: int) -> int:
        return OWN + SLOT * k

    @property
    def jerk_index(self) -> int:
        return OWN + SLOT * self.max_in_degree

    @property
    def time_index(self) -> int:
        return OWN + SLOT * self.max_in_degree + 3


def measured_accel(f, t, x, u, xp=SCALAR) -> list:
    """a_i = etaddot_i at (t, x) under the applied u: the true acceleration
    (docs/usv.md#measured-acceleration) from the plant's right-hand side ``f``."""
    xd = f(t, x, u)
    return dyn.accel(xp.cos(x[2]), xp.sin(x[2]), (xd[3], xd[4], xd[5]), (x[3], x[4], x[5]))


class FormationTask:
    """The formation graph as data, and the task's functions over it.

    ``plan[i]``: follower i's observation slots, fixed by the graph: ``(node j, w_ij, E_ij,
    is_leader)`` with E_ij = E_iL - E_jL (E_iL for the leader), in slot order (the leader
    first if it is an in-neighbour, then followers by index).
    """

    def __init__(self, adjacency, offsets) -> None:
        n = len(offsets)
        neigh, weights = [], []
        for i in range(1, n + 1):
            js = tuple(j for j in range(n + 1) if adjacency[i][j] > 0.0)
            d = sum(adjacency[i][j] for j in js)
            neigh.append(js)
            weights.append(tuple(adjacency[i][j] / d for j in js))
        self.n_followers = n
        self.neighbours = tuple(neigh)
        self.weights = tuple(weights)
        self.offsets = offsets
        self.max_in_degree = max(len(js) for js in neigh)
        self.obs_size = obs_size(self.max_in_degree)
        self.plan = []
        for i in range(n):
            e_i = offsets[i]
            self.plan.append(tuple(
                (j, w, tuple(e_i) if j == 0 else tuple(e_i[c] - offsets[j - 1][c] for c in range(3)),
                 1.0 if j == 0 else 0.0)
                for j, w in zip(neigh[i], weights[i])))

    def constants(self, full=None):
        """The observation's constant entries for :meth:`observe`, per follower: its slots as
        ``(j, w_ij, E_ij (3), present, is_leader, w_ij)`` (the last three as observation
        components) and the zero padding of its unused slots. ``full(v)``: how a constant is
        a component (floats by default; ``(N,)`` arrays for a batch, so that the flat
        observation is one array call)."""
        full = full or float
        slots = [tuple((j, w, *e, full(1.0), full(is_leader), full(w)) for j, w, e, is_leader in plan)
                 for plan in self.plan]
        pads = [[full(0.0)] * (SLOT * (self.max_in_degree - len(plan))) for plan in self.plan]
        return slots, pads

    def observe(self, xs, accs, lead, t, consts, xp=SCALAR):
        """Every agent's observation components (agent order, layout of the env card) and z.

        ``xs[i]``/``accs[i]``: follower i's state (6) and measured acceleration (3) components;
        ``lead``: (eta_L, etadot_L, etaddot_L, etadddot_L); ``consts``: :meth:`constants`.
        Returns ``(flat, zs)``: the flat list of all agents' observation components and
        z_i = eta_i - sum_j w_ij (eta_j + E_ij) per follower
        (docs/usv.md#graph-and-formation-errors)."""
        # node j (0 = the leader, j = follower j): (eta, etadot + a as one list of 6)
        nodes = [(lead[0], [*lead[1], *lead[2]])]
        cos, sin = xp.cos, xp.sin
        for x, a in zip(xs, accs):
            c, s = cos(x[2]), sin(x[2])  # etadot = R(psi) nu, body to earth (docs/usv.md#dynamics)
            nodes.append((x[:3], [c * x[3] - s * x[4], s * x[3] + c * x[4], x[5], *a]))
        tail = [*lead[3], t]
        layout, pads = consts
        flat: list = []
        zs = []
        for i, slots in enumerate(layout):
            eta, rest = nodes[i + 1]
            flat += eta
            flat += rest
            z0, z1, z2 = eta
            for j, w, e0, e1, e2, h0, h1, h2 in slots:
                eta_j, rest_j = nodes[j]
                p0, p1, p2 = eta_j[0] + e0, eta_j[1] + e1, eta_j[2] + e2
                z0, z1, z2 = z0 - w * p0, z1 - w * p1, z2 - w * p2
                flat += (h0, h1, h2, p0, p1, p2)
                flat += rest_j
            flat += pads[i]
            flat += tail
            zs.append((z0, z1, z2))
        return flat, zs

    @staticmethod
    def rewards(zs, us, dt) -> list:
        """Per agent: -dt [sum_c (z_c / zs_c)^2 + 0.01 sum_c (tau_c / tau_max_c)^2] (env card)."""
        s0, s1, s2 = Z_SCALE
        h0, h1, h2 = TAU_MAX
        out = []
        for z, u in zip(zs, us):
            ez = (z[0] / s0) ** 2 + (z[1] / s1) ** 2 + (z[2] / s2) ** 2
            eu = (u[0] / h0) ** 2 + (u[1] / h1) ** 2 + (u[2] / h2) ** 2
            out.append(-dt * (ez + EFFORT_WEIGHT * eu))
        return out
