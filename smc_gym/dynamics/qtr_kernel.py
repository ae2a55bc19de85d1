"""Compiled QTR plant step (numba), a batch or one env: RK4 of :func:`smc_gym.dynamics.qtr.rhs`.

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles :func:`~smc_gym.dynamics.qtr.rhs`
as it stands (:func:`smc_gym.jit.compiled_copies`, with the compiled float backend) and the
RK4 of :func:`smc_gym.dynamics.integrators.make_rk4_array`; this module glues them, one row
per env (paper eq. 1 with Delta M(t) of docs/qtr.md#disturbance-torque at every RK4 stage).
Same floats as the numpy path ``rk4(QTRRHS(model, ds, da, ARRAY).f, ...)`` of the native
vector env (``tests/test_batched_kernels.py``). The single env runs the same kernel on a
batch of one (:class:`Stepper`), fused with the composite disturbance its ``info`` reports
(:func:`~smc_gym.dynamics.qtr.composite_disturbance`, compiled as it stands): the same floats
as its pure-Python ``rk4(QTRRHS(model, ds, da).f, ...)`` (``tests/test_qtr_single_kernel.py``).

Why: at N = 64 the numpy RK4 is ~30 numpy calls per stage (~1 us each whatever N), four
stages per 1 ms control step; the loop below does the same arithmetic in ~10 us for 64 envs.
On one env, the four Python calls of ``rhs`` and the disturbance for ``info`` are ~11 us of
a step (busy machine; ~20 us in the profile of issue #22); one compiled call does both in ~3 us.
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

_COMPILED = jit.compiled_copies([qd.rhs, qd.composite_disturbance, qd.delta_m])
RHS, DIST = _COMPILED["rhs"], _COMPILED["composite_disturbance"]
XP = jit.float_backend()


def _model(c):
    """A model as numba reads it (attributes): the :class:`~smc_gym.dynamics.qtr.QTRModel`
    fields in a row ``c`` of :func:`pack`'s M (13 floats)."""
    return ModelTuple(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12])


_model_c = jit.njit(_model)


def _f_batch(t, X, U, q):
    """d/dt X for a batch: row i env i (6 states: phi, p, theta, q, psi, r in rad, rad/s)
    under the moments U[i] (3, N m) at time t[i] (s); q = (M, D): env i's model coefficients
    M[i] (QTRModel's fields in order) and disturbance scales D[i] = (ds, da)."""
    M, D = q
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x, u = X[i], U[i]
        d = RHS(t[i], (x[0], x[1], x[2], x[3], x[4], x[5]), (u[0], u[1], u[2]), _model_c(M[i]), D[i, 0], D[i, 1], XP)
        for k in range(6):
            out[i, k] = d[k]
    return out


advance_batch = jit.batch_rk4(_f_batch, "qtr")


def _step_info(t0, x, u, dt, n_sub, q, t1, nom):
    """One env's step and what its ``info`` reports after it: x (6 floats, rad and rad/s)
    advanced from t0 by dt (s) under the moments u (3 floats, N m) by :data:`advance_batch`
    on a batch of one (the same RK4 and rhs: no second copy of the plant), with q =
    ``pack(true model, ds, da, 1)``; then :func:`~smc_gym.dynamics.qtr.composite_disturbance`
    at (t1, the new state, u) with the nominal model's coefficients ``nom`` (13,). Returns
    12 floats: the new state, then sigma_true (3, rad/s^2) and tau_d (3)."""
    T = np.empty(1)
    T[0] = t0
    X = np.empty((1, 6))
    for k in range(6):
        X[0, k] = x[k]
    U = np.empty((1, 3))
    for k in range(3):
        U[0, k] = u[k]
    y = advance_batch(T, X, U, dt, n_sub, q)[0]
    M, D = q
    d = DIST(t1, (y[0], y[1], y[2], y[3], y[4], y[5]), u, _model_c(M[0]), _model_c(nom), D[0, 0], D[0, 1], XP)
    return y[0], y[1], y[2], y[3], y[4], y[5], d[0], d[1], d[2], d[3], d[4], d[5]


step_info = jit.njit(_step_info)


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


class Stepper:
    """The single env's compiled step (:meth:`QTRAttitudeEnv._make_stepper`): ``step(t0, x, u,
    t1)`` -> 12 floats (:func:`_step_info`), the same floats as ``rk4(QTRRHS(model, ds, da).f,
    t0, x, u, dt, n_sub)`` followed by ``composite_disturbance(t1, x', u, model, nominal, ds, da)``
    (``tests/test_qtr_single_kernel.py``). ``model``/``nominal`` the true and nominal models
    (floats), ``ds``/``da`` the Delta M scales (torque / acceleration entry), dt (s).

    An object holding arrays, not a compiled function, so that an env holding it pickles; the
    compiled kernel is a module global, found again on loading."""

    __slots__ = ("qc", "nom", "dt", "n_sub")

    def __init__(self, model: qd.QTRModel, nominal: qd.QTRModel, ds: float, da: float, dt: float, n_sub: int) -> None:
        self.qc = pack(model, ds, da, 1)
        self.nom = pack(nominal, 0.0, 0.0, 1)[0][0].copy()
        self.dt, self.n_sub = dt, n_sub

    def step(self, t0, x, u, t1) -> tuple:
        return step_info(t0, tuple(x), tuple(u), self.dt, self.n_sub, self.qc, t1, self.nom)
