"""What the compiled USV follower laws need (:mod:`agents.compiled`; numba, one env).

Nothing here restates a law: the law of the policy class (``kernel_law``, e.g.
:func:`agents.usv.asofntsmc.follower_law`) is compiled as it stands with compiled copies of
the observation parsing of :mod:`agents.usv.common`, the law's per-component helpers,
:func:`smc_gym.backend.sig` and the nominal model of :mod:`smc_gym.dynamics.usv`; this module
makes those copies and the namedtuples that carry the gains and the vessel model.
"""

from __future__ import annotations

import functools
from collections import namedtuple

from agents.compiled import as_tuple, dataclass_fields
from agents.usv import asofntsmc, common
from smc_gym import backend, jit
from smc_gym.dynamics import usv as dyn

# the nominal-model helpers a law may call as dyn.<name>
DYN_HELPERS = ("rot", "rot_t", "m_mul", "minv_mul", "s_mul", "c_mul", "dbar_mul", "n_body", "jn_mul", "m_eta_mul",
               "m_eta_inv_mul", "m_eta_inv_dot_mul", "n_eta", "n_eta_dot")

GainsTuple = namedtuple("GainsTuple", dataclass_fields(asofntsmc.ASOFNTSMCGains))
VesselTuple = namedtuple("VesselTuple", dataclass_fields(dyn.USVParams, "det"))


@functools.cache
def env() -> dict:
    """The compiled names a follower law's globals refer to."""
    parts = jit.compiled_copies([common.parse, common.generalized_errors, backend.sig])
    # the per-component helpers of the ASOFNTSMC/ASONTSMC law
    helpers = jit.compiled_copies([asofntsmc._surfaces, asofntsmc._inner], {"sig": parts["sig"]})
    return {"dyn": jit.compiled_module(dyn, DYN_HELPERS), **parts, **helpers}


def args(policy) -> tuple:
    """(gains, vessel, (dt, tau_max, n_slots, j_idx)) of a follower policy, as the law takes them."""
    rest = (float(policy.dt), tuple(float(v) for v in policy.tau_max), int(policy.n_slots), int(policy.j_idx))
    return as_tuple(GainsTuple, policy.gains), as_tuple(VesselTuple, policy.p, det=policy.p.det), rest
