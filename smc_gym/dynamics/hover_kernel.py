"""Compiled hover plant step (numba): RK4 of :func:`smc_gym.dynamics.hover.plant_deriv`.

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles :func:`~smc_gym.dynamics.hover.
plant_deriv`, :func:`~smc_gym.dynamics.hover.rhs` and :func:`~smc_gym.dynamics.hover.
pulse_torque` as they stand (:func:`smc_gym.jit.compiled_copies`, with the compiled float
backend) and the RK4 of :func:`smc_gym.dynamics.integrators.make_rk4_array`; this module
glues them. Same floats as the pure-Python path (``tests/test_jit.py``).
"""

from __future__ import annotations

import numpy as np

from smc_gym import jit
from smc_gym.dynamics import hover
from smc_gym.dynamics.integrators import make_rk4_array

DERIV = jit.compiled_copies([hover.plant_deriv, hover.rhs, hover.pulse_torque])["plant_deriv"]
XP = jit.float_backend()


def _f(t, X, U, q):
    """d/dt X (rows of 6 states) under U (rows: tau (3, N m), mass_on), q = plant_constants."""
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x, u = X[i], U[i]
        d = DERIV(t, (x[0], x[1], x[2], x[3], x[4], x[5]), (u[0], u[1], u[2]), u[3], q, XP)
        for k in range(6):
            out[i, k] = d[k]
    return out


_f_c = jit.njit(_f)
# its own name: numba caches by function name, and the USV kernel compiles the same closure code
_rows = jit.njit(jit.renamed(make_rk4_array(_f_c), "hover_rk4_rows"))


def _advance(t0, x, u, dt, n_sub, q):
    """x (6 floats) advanced from t0 by dt (s) in n_sub RK4 sub-steps under u = (tau, mass_on)."""
    X = np.empty((1, 6))
    for k in range(6):
        X[0, k] = x[k]
    U = np.empty((1, 4))
    for k in range(4):
        U[0, k] = u[k]
    return _rows(t0, X, U, dt, n_sub, q)[0]


advance = jit.njit(_advance)


def _f_batch(t, X, U, q):
    """d/dt X for a batch: row i env i (6 states) under U[i] (tau, mass_on) at time t[i], with
    q = (C, P, pushes): env i's scalar constants C[i] and pulses P[i] (make_batch_stepper)."""
    C, P, pushes = q
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x, u, c = X[i], U[i], C[i]
        xi, ui = (x[0], x[1], x[2], x[3], x[4], x[5]), (u[0], u[1], u[2])
        if pushes:
            p = P[i]
            qp = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], True, c[10], p[0], p[1], p[2], p[3], p[4], p[5])
            d = DERIV(t[i], xi, ui, u[3], qp, XP)
        else:  # no pulse arrays to slice per row
            qn = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], False, c[10], NO_PULSE, NO_PULSE, NO_PULSE,
                  NO_PULSE, NO_PULSE, NO_PULSE)
            d = DERIV(t[i], xi, ui, u[3], qn, XP)
        for k in range(6):
            out[i, k] = d[k]
    return out


NO_PULSE = (0.0,)


_fb_c = jit.njit(_f_batch)
_batch_rows = jit.njit(jit.renamed(make_rk4_array(_fb_c), "hover_rk4_batch_rows"))


def _advance_batch(t, X, U, dt, n_sub, q):
    """``_batch_rows`` through a plain function, which numba's disk cache serves (see
    :func:`smc_gym.dynamics.integrators.make_rk4_array`)."""
    return _batch_rows(t, X, U, dt, n_sub, q)


advance_batch = jit.njit(_advance_batch)


def make_batch_stepper(q: tuple, n: int, dt: float, n_sub: int):
    """``step(t0, X, u) -> X'`` for the native vector env: X the (6, n) component-first states,
    t0 a float or (n,) times (s), u the batched PlantInput (3 torques, ``mass_on``: floats or
    (n,) arrays); q = plant_constants of the stacked episodes (floats or (n,) arrays, pulses
    (n_pulses, n))."""
    C = np.empty((n, 11))
    for k in range(11):
        C[:, k] = q[k]
    pulses = [np.asarray(a, dtype=np.float64) for a in q[11:]]
    P = np.empty((n, 6, pulses[0].shape[0]))  # env i's pulses contiguous in P[i]
    for k, a in enumerate(pulses):
        P[:, k] = a.T if a.ndim == 2 else a  # per env (n_pulses, n), or the same for all (the dummy pulse)
    return BatchStepper((C, P, bool(q[9])), n, dt, n_sub).step


class BatchStepper:
    """:func:`make_batch_stepper`'s ``step``: an object (no compiled function inside), so that
    an env holding it pickles; the compiled kernels are module globals, found again on loading."""

    __slots__ = ("qc", "n", "dt", "n_sub")

    def __init__(self, qc, n, dt, n_sub) -> None:
        self.qc, self.n, self.dt, self.n_sub = qc, n, dt, n_sub

    def step(self, t0, X, u):
        n = self.n
        T = np.broadcast_to(np.asarray(t0, dtype=np.float64), (n,)).copy()
        U = np.empty((n, 4))
        U[:, 0], U[:, 1], U[:, 2], U[:, 3] = u[0], u[1], u[2], u.mass_on
        return advance_batch(T, np.ascontiguousarray(X.T), U, self.dt, self.n_sub, self.qc).T


def make_stepper(q: tuple, dt: float, n_sub: int):
    """``step(t0, x, u) -> x'`` (lists) for the env's base step: u is the PlantInput of
    ``_actuate`` (3 torques and ``mass_on``); q = the episode's plant_constants (floats)."""
    n = 11  # q's scalars, then the six pulse tuples
    qc = tuple(float(v) if i != 9 else bool(v) for i, v in enumerate(q[:n])) + tuple(
        tuple(float(v) for v in a) for a in q[n:])
    return Stepper(qc, dt, n_sub).step


class Stepper:
    """:func:`make_stepper`'s ``step``: an object (no compiled function inside), so that an env
    holding it pickles; the compiled kernels are module globals, found again on loading."""

    __slots__ = ("qc", "dt", "n_sub")

    def __init__(self, qc, dt, n_sub) -> None:
        self.qc, self.dt, self.n_sub = qc, dt, n_sub

    def step(self, t0, x, u):
        return advance(t0, (x[0], x[1], x[2], x[3], x[4], x[5]), (u[0], u[1], u[2], u.mass_on), self.dt, self.n_sub,
                       self.qc).tolist()
