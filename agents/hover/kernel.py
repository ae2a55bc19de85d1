"""The hover plant's compiled pieces for a law that runs compiled (:mod:`agents.compiled`;
numba, one env).

Nothing here restates a law: the class that owns one declares it (``kernel_law``:
:func:`agents.hover.common.stw_law` on :class:`~agents.hover.common.HoverSTWPolicy`, MSTW
and STW, with its gains' namedtuple) and builds its kernel with :func:`env` and :func:`args`.
This module imports only downward (:func:`smc_gym.backend.sig`, the plant rhs and allocation
of :mod:`smc_gym.dynamics.hover`, the law's nominal model), nothing of agents.hover: it makes
compiled copies of those and the namedtuple that carries the nominal model.
"""

from __future__ import annotations

import functools
from collections import namedtuple

from agents.compiled import as_tuple, dataclass_fields
from smc_gym import backend, jit
from smc_gym.dynamics import hover as hv

NominalTuple = namedtuple("NominalTuple", dataclass_fields(hv.HoverParams))


@functools.cache
def env() -> dict:
    """The compiled names stw_law's globals refer to."""
    return {"hv": jit.compiled_module(hv, ("rhs", "allocate")), **jit.compiled_copies([backend.sig])}


def args(policy, gains_tuple) -> tuple:
    """(gains, nominal, (dt, sigma1, sigma2, voltage_out)) of a hover policy, as stw_law takes
    them; ``gains_tuple`` is the namedtuple class of the law's gains."""
    s1, s2 = policy.exponents()
    rest = (float(policy.dt), float(s1), float(s2), bool(policy.voltage_out))
    return as_tuple(gains_tuple, policy.gains), as_tuple(NominalTuple, policy.nominal), rest
