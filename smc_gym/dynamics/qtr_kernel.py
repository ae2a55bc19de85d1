"""Compiled QTR plant step for a batch (numba): RK4 of :func:`smc_gym.dynamics.qtr.rhs`.

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles :func:`~smc_gym.dynamics.qtr.rhs`
as it stands (:func:`smc_gym.jit.compiled_copies`, with the compiled float backend) and the
RK4 of :func:`smc_gym.dynamics.integrators.make_rk4_array`; this module glues them, one row
per env (paper eq. 1 with Delta M(t) of docs/qtr.md#disturbance-torque at every RK4 stage).
Same floats as the numpy path ``rk4(QTRRHS(model, ds, da, ARRAY).f, ...)`` of the native
vector env (``tests/test_batched_kernels.py``).

Why: at N = 64 the numpy RK4 is ~30 numpy calls per stage (~1 us each whatever N), four
stages per 1 ms control step; the loop below does the same arithmetic in ~10 us for 64 envs.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import fields

import numpy as np

from smc_gym import jit
from smc_gym.dynamics import qtr as qd

#: the coefficients of :class:`~smc_gym.dynamics.qtr.QTRModel` as numba reads them (attributes)
ModelTuple = namedtuple("ModelTuple", [f.name for f in fields(qd.QTRModel)])
N_COEF = len(ModelTuple._fields)

RHS = jit.compiled_copies([qd.rhs])["rhs"]
XP = jit.float_backend()


def _f_batch(t, X, U, q):
    """d/dt X for a batch: row i env i (6 states: phi, p, theta, q, psi, r in rad, rad/s)
    under the moments U[i] (3, N m) at time t[i] (s); q = (M, D): env i's model coefficients
    M[i] (QTRModel's fields in order) and disturbance scales D[i] = (ds, da)."""
    M, D = q
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x, u, c = X[i], U[i], M[i]
        m = ModelTuple(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12])
        d = RHS(t[i], (x[0], x[1], x[2], x[3], x[4], x[5]), (u[0], u[1], u[2]), m, D[i, 0], D[i, 1], XP)
        for k in range(6):
            out[i, k] = d[k]
    return out


advance_batch = jit.batch_rk4(_f_batch, "qtr")


def pack(model: qd.QTRModel, ds, da, n: int) -> tuple:
    """(M (n, 13), D (n, 2)): the batch's coefficients and disturbance scales as the kernel
    reads them; ``model``'s fields and ``ds``, ``da`` are floats or (n,) arrays."""
    M = np.empty((n, N_COEF))
    for k, name in enumerate(ModelTuple._fields):
        M[:, k] = getattr(model, name)
    D = np.empty((n, 2))
    D[:, 0], D[:, 1] = ds, da
    return M, D


def make_batch_stepper(model: qd.QTRModel, ds, da, n: int, dt: float, n_sub: int):
    """``step(t0, X, u) -> X'`` for the native vector env: X the (6, n) component-first
    states, t0 a float or (n,) times (s), u the 3 moments (N m; floats or (n,) arrays);
    ``model`` the stacked true models (:meth:`QTRAttitudeEnv._true_model` of the stacked
    episodes), ``ds``/``da`` the Delta M scales (torque / acceleration entry)."""
    return jit.BatchStepper(__name__, pack(model, ds, da, n), n, 3, dt, n_sub).step
