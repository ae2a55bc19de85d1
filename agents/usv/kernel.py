"""The USV plant's compiled pieces for a follower law that runs compiled (:mod:`agents.compiled`;
numba, one env).

Nothing here restates a law, and nothing here knows one: the class that owns a law declares it
(``kernel_law``, e.g. :func:`agents.usv.asofntsmc.follower_law` on
:class:`~agents.usv.asofntsmc.ASOFNTSMC`, with its own helpers and its gains' namedtuple) and
builds its kernel with :func:`env` and :func:`args`. This module imports only downward (the
observation parsing of :mod:`agents.usv.common`, :func:`smc_gym.backend.sig`, the nominal
model of :mod:`smc_gym.dynamics.usv`), never a controller module: it makes compiled copies of
those pieces and the namedtuple that carries the vessel model, and :func:`stacked_act`, the law of
every follower of one env in one compiled call (the single-agent view's
:class:`~agents.usv.common.StackedPolicy`).
"""

from __future__ import annotations

import functools
from collections import namedtuple

import numpy as np

from agents import compiled
from agents.compiled import as_tuple, dataclass_fields
from agents.usv import common
from smc_gym import backend, jit
from smc_gym.dynamics import usv as dyn

# the nominal-model helpers a law may call as dyn.<name>
DYN_HELPERS = ("rot", "rot_t", "m_mul", "minv_mul", "s_mul", "c_mul", "dbar_mul", "n_body", "jn_mul", "m_eta_mul",
               "m_eta_inv_mul", "m_eta_inv_dot_mul", "n_eta", "n_eta_dot")

VesselTuple = namedtuple("VesselTuple", dataclass_fields(dyn.USVParams, "det"))


@functools.cache
def env(helpers: tuple = ()) -> dict:
    """The compiled names a follower law's globals refer to: the shared parsing, ``sig``, the
    nominal model as ``dyn``, and ``helpers``, the law's own per-component functions (declared
    by the class that owns the law), compiled with ``sig``."""
    parts = jit.compiled_copies([common.parse, common.generalized_errors, backend.sig])
    own = jit.compiled_copies(list(helpers), {"sig": parts["sig"]})
    return {"dyn": jit.compiled_module(dyn, DYN_HELPERS), **parts, **own}


def args(policy, gains_tuple) -> tuple:
    """(gains, vessel, (dt, tau_max, n_slots, j_idx)) of a follower policy, as a follower law
    takes them; ``gains_tuple`` is the namedtuple class of the law's gains."""
    rest = (float(policy.dt), tuple(float(v) for v in policy.tau_max), int(policy.n_slots), int(policy.j_idx))
    return as_tuple(gains_tuple, policy.gains), as_tuple(VesselTuple, policy.p, det=policy.p.det), rest


LAW = XP = GAINS = MODEL = None  # bound per law in the compiled copy of _act_stacked (stacked_act)


def _act_stacked(O, S, gains, model, rest):
    """(U (n m,), S' (n, n_state)): ``LAW`` as :func:`agents.compiled._act` calls it, on each
    follower i = 0..n-1 in order, with its observation O[i n_obs:(i+1) n_obs] (n_obs = O.size /
    n) and its states S[i]; U is the followers' actions stacked in that order."""
    n, ns = S.shape
    m = O.shape[0] // n
    g, md = GAINS(*gains), MODEL(*model)
    u, s = LAW(O[:m], S[0], g, md, *rest, XP)  # follower 0 first: its action's length sizes U
    k = len(u)
    U = np.empty(n * k)
    S2 = np.empty((n, ns))
    for i in range(n):
        if i > 0:
            u, s = LAW(O[i * m:(i + 1) * m], S[i], g, md, *rest, XP)
        for c in range(k):
            U[i * k + c] = u[c]
        for j in range(ns):
            S2[i, j] = s[j]
    return U, S2


def stacked_act(policy):
    """``act(obs (n n_obs,), S (n, n_state)) -> (u (n m,), S')``: ``policy.kernel_law``
    compiled once for all n followers of one env that share ``policy``'s gains and model
    (one call per step instead of one per follower; the same floats, the same law copy as
    :func:`agents.compiled.make_act`'s)."""
    gains, model, rest = policy.kernel_args()
    law = compiled._compiled(_act_stacked, "stacked", type(policy).kernel_law, policy.kernel_env(), type(gains),
                             type(model))
    gains, model, rest = tuple(gains), tuple(model), tuple(rest)

    def act(obs, S):
        return law(obs, S, gains, model, rest)

    return act
