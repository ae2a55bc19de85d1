"""The QTR plant's compiled pieces for a law that runs compiled (:mod:`agents.compiled`; numba,
one env or a batch).

Nothing here restates a law: the class that owns one declares it (``kernel_law``:
:func:`agents.qtr.lfntsm_eso.lfntsm_law` on :class:`~agents.qtr.lfntsm_eso.LFNTSMESO`,
:func:`agents.qtr.fntsm_eso.fntsm_law` on :class:`~agents.qtr.fntsm_eso.FNTSMESO`: the ESO
phase and the output of :mod:`agents.qtr.common` around the scheme's channel) and builds its
kernel with :func:`env` (given the law's own functions), :func:`args` and :func:`pack` (one
env). This module imports only downward (:func:`smc_gym.backend.sig`, the nominal
model's ``f_terms``/``g_times`` of :mod:`smc_gym.dynamics.qtr`, and the namedtuple that carries
the model), nothing of agents.qtr.
"""

from __future__ import annotations

import functools

import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from agents.compiled import as_tuple
from smc_gym import backend, jit
from smc_gym.dynamics import qtr as qd
from smc_gym.dynamics.qtr_kernel import ModelTuple  # QTRModel's fields, made at import


@functools.cache
def env(helpers: tuple = ()) -> dict:
    """The compiled names a QTR law's globals refer to: the nominal model as ``qd``, ``sig``,
    and ``helpers``, the law's own functions (declared by the class that owns the law),
    compiled with those (calls between them stay compiled)."""
    base = {"qd": jit.compiled_module(qd, ("f_terms", "g_times")), **jit.compiled_copies([backend.sig])}
    return {**base, **jit.compiled_copies(list(helpers), base)}


def args(c, model: qd.QTRModel, h, ek) -> tuple:
    """(c, model, (h, ek)) as a QTR ``kernel_law(o, s, c, model, h, ek, xp)`` takes them: the
    channel constants ``c`` (a namedtuple; numbers as floats, the reaching flag a bool) and the
    nominal model as namedtuples, g_hat^-1 ``h`` and the ESO constants ``ek`` as float tuples
    (one compiled signature whatever numbers a user passed)."""
    c = type(c)(*(v if isinstance(v, bool) else float(v) for v in c))
    return c, as_tuple(ModelTuple, model), (tuple(float(v) for v in h), tuple(float(v) for v in ek))


LAW = XP = GAINS = MODEL = store = NC = None  # bound per law in the compiled copies of _act_packed (agents.compiled.make_act)
NM = len(ModelTuple._fields)


def _act_packed(o, st, U, P):
    """:func:`agents.compiled._act` with its arguments read from the float array ``P`` of
    :func:`pack`: the channel constants (``NC``, a namedtuple of class ``GAINS``), the model
    (``NM``, ``MODEL``), h (5), ek (4)."""
    b = NC + NM
    c, m = GAINS(*to_fixed_tuple(P[:NC], NC)), MODEL(*to_fixed_tuple(P[NC:b], NM))
    u, s = LAW(o, st, c, m, to_fixed_tuple(P[b:b + 5], 5), to_fixed_tuple(P[b + 5:b + 9], 4), XP)
    return store(u, s, U, st)


def pack(c, model, rest) -> tuple:
    """``(driver, P, bind)`` of :func:`agents.compiled.make_act` from :func:`args`' values:
    every number in one float array (the reaching flag of LFNTSM as 1.0 / 0.0, which the law
    reads as a truth value: the same floats)."""
    h, ek = rest
    return _act_packed, np.array([*c, *model, *h, *ek], dtype=np.float64), {"NC": len(c)}
