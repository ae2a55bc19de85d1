"""Compiled USV control step (numba): the RK4 of every follower over one control period, for
one env (:func:`make_stepper`) or for a batch of envs (:class:`BatchStepper`, the vector env's).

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


def _f(t, X, U, qm):
    """d/dt X: row i follower i's state (6,) under its tau U[i] (3,); qm = (usv.model_constants,
    memo), memo (4,) = (t, ds tau_w(t)) of the last time seen.

    tau_w(t) is computed once per distinct time for all rows (RK4's two midpoint stages share
    one), as the Python path memoises it per stage time: the same floats.
    """
    q, m = qm
    if t != m[0]:
        m[1], m[2], m[3] = _wave_c(t, q[13], XP.sin, XP.cos)
        m[0] = t
    w = (m[1], m[2], m[3])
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
"""``step_rows(t0, X, U, dt, n_sub, qm) -> X'``: followers' states X (n, 6) advanced from t0 (s)
by dt (s) in n_sub RK4 sub-steps under held body-frame taus U (n, 3); qm as :func:`_f` reads it."""

_accel_c = jit.njit(usv.accel)


def _accels(t, X, U, qm):
    """Row i: follower i's etaddot (m/s^2, m/s^2, rad/s^2) at (t, X[i]) under U[i]
    (docs/usv.md#measured-acceleration); qm as :func:`_f` reads it."""
    D = _f_c(t, X, U, qm)
    out = np.empty((X.shape[0], 3))
    for i in range(X.shape[0]):
        a = _accel_c(math.cos(X[i, 2]), math.sin(X[i, 2]), (D[i, 3], D[i, 4], D[i, 5]), (X[i, 3], X[i, 4], X[i, 5]))
        for k in range(3):
            out[i, k] = a[k]
    return out


accels = jit.njit(_accels)


def _advance(t0, t1, X, U, dt, n_sub, qa, bounds):
    """(X', A', code): states at t1 = t0 + dt, their accelerations, and 0 (finite), 1 (a
    non-finite state or acceleration) or 2 (a state beyond ``bounds``), checked in that
    order like the pure-Python step. ``qa``: :func:`usv.model_constants` as a float array and
    ``bounds`` (6,) an array too (an array argument unboxes in ~0.1 us, a tuple of 15 floats in ~1 us)."""
    q = (qa[0], qa[1], qa[2], qa[3], qa[4], qa[5], qa[6], qa[7], qa[8], qa[9], qa[10], qa[11], qa[12], qa[13], qa[14])
    qm = (q, np.full(4, math.nan))  # tau_w memo: no time seen yet
    Y = step_rows(t0, X, U, dt, n_sub, qm)
    A = np.zeros((X.shape[0], 3))
    for v in Y.ravel():
        if not math.isfinite(v):
            return Y, A, 1
    for i in range(Y.shape[0]):
        for k in range(6):
            if abs(Y[i, k]) > bounds[k]:
                return Y, A, 2
    A = accels(t1, Y, U, qm)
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
    q = np.array(usv.model_constants(p, float(ds), dmode), dtype=np.float64)
    if q.shape != (15,):  # _advance reads the 15 constants by position
        raise ValueError(f"usv.model_constants gave {q.shape[0]} constants; the compiled step reads 15")
    b = np.array(bounds, dtype=np.float64)
    # a partial of a module-level function: an env holding it pickles (no compiled object inside)
    return partial(_step, q, b, float(dt), int(n_sub))


def _step(q, b, dt, n_sub, t0: float, t1: float, xs: list, us: list):
    """:func:`make_stepper`'s ``step`` with the episode's constants ``q`` and ``bounds`` b (arrays)."""
    Y, A, code = advance(float(t0), float(t1), np.array(xs, dtype=np.float64), np.array(us, dtype=np.float64), dt,
                         n_sub, q, b)
    return Y.tolist(), (A.tolist() if code == 0 else None), REASONS[code]


# ------------------------------------------------------------- a batch of envs (vector env)
def _f_batch(t, X, U, q):
    """d/dt X for a batch: column r = i N + e is follower i of env e (the vector env's (6, n, N)
    state with the followers flattened, a view), under U[:, r] at env e's time t[e]; q = (the
    model constants of :func:`usv.model_constants`, env e's disturbance scale DS[e]).

    ds tau_w(t) is ds * (tau_w(t) with ds = 1), the same float (x 1.0 is exact), so tau_w is
    evaluated once per distinct time (once for the whole batch while all envs share it)."""
    c, DS = q
    N = t.shape[0]
    out = np.empty_like(X)
    t_last = math.nan
    w0 = w1 = w2 = 0.0
    for e in range(N):
        te = t[e]
        if te != t_last:
            w0, w1, w2 = _wave_c(te, 1.0, XP.sin, XP.cos)
            t_last = te
        ds = DS[e]
        qe = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12], ds, c[14])
        w = (ds * w0, ds * w1, ds * w2)
        for r in range(e, X.shape[1], N):
            d = _deriv_c((X[0, r], X[1, r], X[2, r], X[3, r], X[4, r], X[5, r]), math.cos(X[2, r]), math.sin(X[2, r]),
                         (U[0, r], U[1, r], U[2, r]), w, qe)
            for k in range(6):
                out[k, r] = d[k]
    return out


_fb_c = jit.njit(_f_batch)
_batch_rows = jit.njit(jit.renamed(make_rk4_array(_fb_c), "usv_rk4_batch_rows"))


def _advance_batch(t, X, U, dt, n_sub, q):
    """``_batch_rows`` through a plain function, which numba's disk cache serves (see
    :func:`smc_gym.dynamics.integrators.make_rk4_array`)."""
    return _batch_rows(t, X, U, dt, n_sub, q)


def _accels_batch(t, X, U, q):
    """Column r of the (3, n N) result: the etaddot (m/s^2, m/s^2, rad/s^2) of column r of X
    under U[:, r] at its env's time (:func:`_f_batch`'s layout; docs/usv.md#measured-acceleration)."""
    D = _fb_c(t, X, U, q)
    out = np.empty((3, X.shape[1]))
    for r in range(X.shape[1]):
        a = _accel_c(math.cos(X[2, r]), math.sin(X[2, r]), (D[3, r], D[4, r], D[5, r]), (X[3, r], X[4, r], X[5, r]))
        for k in range(3):
            out[k, r] = a[k]
    return out


advance_batch = jit.njit(_advance_batch)
accels_batch = jit.njit(_accels_batch)


class BatchStepper:
    """The vector env's plant on a batch, compiled: ``step(t0, x, u)`` RK4 over one control
    period and ``accel(t, x, u)`` the measured accelerations, on the env's component-first
    arrays x (6, n, N) (m, m, rad, m/s, m/s, rad/s), u (3, n, N) (N, N, N m) and per-env times
    (N,) (s), with the per-env disturbance scales ``ds`` (N,), read at each call (the env updates
    them in place at its resets). Same floats as :func:`smc_gym.dynamics.integrators.rk4` over
    :func:`usv.make_rhs` on the ARRAY backend (``tests/test_usv_batched_kernels.py``).

    An object holding no compiled function, so an env holding it pickles; the kernels are
    module globals, found again on loading.
    """

    __slots__ = ("c", "ds", "dt", "n_sub")

    def __init__(self, p: usv.USVParams, ds: np.ndarray, dmode: int, dt: float, n_sub: int) -> None:
        self.c = tuple(float(v) for v in usv.model_constants(p, 1.0, dmode))
        self.ds, self.dt, self.n_sub = ds, float(dt), int(n_sub)

    def step(self, t0: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x (6, n, N) advanced from the times t0 (N,) by dt in n_sub RK4 sub-steps under the held u."""
        s = x.shape
        Y = advance_batch(np.ascontiguousarray(t0, dtype=np.float64), np.ascontiguousarray(x).reshape(6, -1),
                          np.ascontiguousarray(u).reshape(3, -1), self.dt, self.n_sub, (self.c, self.ds))
        return Y.reshape(s)

    def accel(self, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """etaddot (3, n, N) at the times t (N,) of the states x under the applied u."""
        A = accels_batch(np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(x).reshape(6, -1),
                         np.ascontiguousarray(u).reshape(3, -1), (self.c, self.ds))
        return A.reshape((3,) + x.shape[1:])
