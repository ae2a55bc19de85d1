"""Compiled USV control step (numba): the RK4 of every follower over one control period.

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles the equations of
:func:`smc_gym.dynamics.usv.deriv` and :func:`smc_gym.dynamics.usv.wave` and the RK4 of
:func:`smc_gym.dynamics.integrators.make_rk4_array` themselves; this module only glues them
(arrays in, arrays out). Same floats as the pure-Python path (``tests/test_jit.py``).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from smc_gym import jit
from smc_gym.dynamics import usv
from smc_gym.dynamics.integrators import make_rk4_array

XP = jit.float_backend()
_wave_c = jit.njit(usv.wave)
_deriv_c = jit.njit(usv.deriv)


def _f(t, X, U, q):
    """d/dt X: row i follower i's state (6,) under its tau U[i] (3,); q = usv.model_constants.

    tau_w(t) is computed once for all rows (the Python path memoises it per stage time).
    """
    w = _wave_c(t, q[13], XP.sin, XP.cos)
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x, u = X[i], U[i]
        d = _deriv_c((x[0], x[1], x[2], x[3], x[4], x[5]), math.cos(x[2]), math.sin(x[2]), (u[0], u[1], u[2]), w, q)
        for k in range(6):
            out[i, k] = d[k]
    return out


_f_c = jit.njit(_f)
# its own name: numba caches by function name, and the hover kernel compiles the same closure code
step_rows = jit.njit(jit.renamed(make_rk4_array(_f_c), "usv_rk4_rows"))
"""``step_rows(t0, X, U, dt, n_sub, q) -> X'``: followers' states X (n, 6) advanced from t0 (s)
by dt (s) in n_sub RK4 sub-steps under held body-frame taus U (n, 3)."""

_accel_c = jit.njit(usv.accel)


def _accels(t, X, U, q):
    """Row i: follower i's etaddot (m/s^2, m/s^2, rad/s^2) at (t, X[i]) under U[i]
    (docs/usv.md#measured-acceleration)."""
    D = _f_c(t, X, U, q)
    out = np.empty((X.shape[0], 3))
    for i in range(X.shape[0]):
        a = _accel_c(math.cos(X[i, 2]), math.sin(X[i, 2]), (D[i, 3], D[i, 4], D[i, 5]), (X[i, 3], X[i, 4], X[i, 5]))
        for k in range(3):
            out[i, k] = a[k]
    return out


accels = jit.njit(_accels)


def _advance(t0, t1, X, U, dt, n_sub, q, bounds):
    """(X', A', code): states at t1 = t0 + dt, their accelerations, and 0 (finite), 1 (a
    non-finite state or acceleration) or 2 (a state beyond ``bounds``), checked in that
    order like the pure-Python step."""
    Y = step_rows(t0, X, U, dt, n_sub, q)
    A = np.zeros((X.shape[0], 3))
    for v in Y.ravel():
        if not math.isfinite(v):
            return Y, A, 1
    for i in range(Y.shape[0]):
        for k in range(6):
            if abs(Y[i, k]) > bounds[k]:
                return Y, A, 2
    A = accels(t1, Y, U, q)
    for v in A.ravel():
        if not math.isfinite(v):
            return Y, A, 1
    return Y, A, 0


advance = jit.njit(_advance)
REASONS = (None, "non_finite", "state_bounds")


def make_stepper(p: usv.USVParams, ds: float, dmode: int, dt: float, n_sub: int, bounds: tuple):
    """``step(t0, t1, xs, us) -> (xs', accs, reason)`` on lists: each follower's state (6
    floats) advanced from t0 to t1 = t0 + dt (s) under its held body-frame tau (3 floats),
    the accelerations at t1 (None on divergence) and the divergence reason (None,
    "non_finite" or "state_bounds"), with the episode's constants."""
    q = tuple(float(v) for v in usv.model_constants(p, float(ds), dmode))
    b = tuple(float(v) for v in bounds)
    # a partial of a module-level function: an env holding it pickles (no compiled object inside)
    return partial(_step, q, b, dt, n_sub)


def _step(q, b, dt, n_sub, t0: float, t1: float, xs: list, us: list):
    """:func:`make_stepper`'s ``step`` with the episode's constants ``q`` and ``bounds`` b."""
    X = np.array(xs, dtype=np.float64)
    U = np.array(us, dtype=np.float64)
    Y, A, code = advance(float(t0), float(t1), X, U, dt, n_sub, q, b)
    return Y.tolist(), (A.tolist() if code == 0 else None), REASONS[code]
