"""The hover plant's compiled pieces for a law that runs compiled (:mod:`agents.compiled`;
numba, one env).

Nothing here restates a law: the class that owns one declares it (``kernel_law``:
:func:`agents.hover.common.stw_law` on :class:`~agents.hover.common.HoverSTWPolicy`, MSTW
and STW, with its gains' namedtuple) and builds its kernel with :func:`env`, :func:`args` and
:func:`pack`.
This module imports only downward (:func:`smc_gym.backend.sig`, the plant rhs and allocation
of :mod:`smc_gym.dynamics.hover`, the law's nominal model), nothing of agents.hover: it makes
compiled copies of those and the namedtuple that carries the nominal model.
"""

from __future__ import annotations

import functools
from collections import namedtuple

import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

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


LAW = XP = GAINS = MODEL = store = None  # bound per law in the compiled copies of _act_packed (agents.compiled.make_act)
NM = len(NominalTuple._fields)


def _act_packed(o, st, U, P):
    """:func:`agents.compiled._act` with its arguments read from the float array ``P`` of
    :func:`pack`: k1, k2, lam (3 each; a namedtuple of class ``GAINS``), the nominal model
    (``NM``, ``MODEL``), dt, sigma1, sigma2 and voltage_out (1.0 / 0.0, back to a bool here)."""
    g = GAINS(to_fixed_tuple(P[0:3], 3), to_fixed_tuple(P[3:6], 3), to_fixed_tuple(P[6:9], 3))
    b = 9 + NM
    u, s = LAW(o, st, g, MODEL(*to_fixed_tuple(P[9:b], NM)), P[b], P[b + 1], P[b + 2], P[b + 3] != 0.0, XP)
    return store(u, s, U, st)


def pack(gains, nominal, rest) -> tuple:
    """``(driver, P, bind)`` of :func:`agents.compiled.make_act` from :func:`args`' values,
    every number in one float array."""
    return _act_packed, np.array([*gains.k1, *gains.k2, *gains.lam, *nominal, *rest], dtype=np.float64), {}
