"""The USV plant's compiled pieces for a follower law that runs compiled (:mod:`agents.compiled`;
numba, one env).

Nothing here restates a law, and nothing here knows one: the class that owns a law declares it
(``kernel_law``, e.g. :func:`agents.usv.asofntsmc.follower_law` on
:class:`~agents.usv.asofntsmc.ASOFNTSMC`, with its own helpers and its gains' namedtuple) and
builds its kernel with :func:`env` and :func:`args`. This module imports only downward (the
observation parsing of :mod:`agents.usv.common`, :func:`smc_gym.backend.sig`, the nominal
model of :mod:`smc_gym.dynamics.usv`), never a controller module: it makes compiled copies of
those pieces and the namedtuple that carries the vessel model.
"""

from __future__ import annotations

import functools
from collections import namedtuple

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
