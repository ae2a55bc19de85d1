"""What the compiled hover laws need (:mod:`agents.compiled`; numba, one env).

Nothing here restates a law: :func:`agents.hover.common.stw_law` (MSTW and STW) is compiled
as it stands with compiled copies of :func:`smc_gym.backend.sig` and of the plant rhs and
allocation of :mod:`smc_gym.dynamics.hover` (the law's nominal model); this module makes
those copies and the namedtuples that carry the gains and the nominal model.
"""

from __future__ import annotations

import functools
from collections import namedtuple

from agents.compiled import as_tuple, dataclass_fields
from smc_gym import backend, jit
from smc_gym.dynamics import hover as hv

GainsTuple = namedtuple("GainsTuple", ["k1", "k2", "lam"])  # what stw_law reads of MSTWGains / STWGains
NominalTuple = namedtuple("NominalTuple", dataclass_fields(hv.HoverParams))


@functools.cache
def env() -> dict:
    """The compiled names stw_law's globals refer to."""
    return {"hv": jit.compiled_module(hv, ("rhs", "allocate")), **jit.compiled_copies([backend.sig])}


def args(policy) -> tuple:
    """(gains, nominal, (dt, sigma1, sigma2, voltage_out)) of a hover policy, as stw_law takes them."""
    s1, s2 = policy.exponents()
    rest = (float(policy.dt), float(s1), float(s2), bool(policy.voltage_out))
    return as_tuple(GainsTuple, policy.gains), as_tuple(NominalTuple, policy.nominal), rest
