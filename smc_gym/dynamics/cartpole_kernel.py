"""Compiled cart-pole plant step (numba): RK4 of :class:`smc_gym.dynamics.cartpole.CartPoleRHS`.

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles the code of
:meth:`CartPoleRHS.f <smc_gym.dynamics.cartpole.CartPoleRHS.f>` as it stands (its ``self`` a
namedtuple holding the same constants ``c``, with the float backend's ``sin``/``cos``) and the
RK4 of :func:`smc_gym.dynamics.integrators.make_rk4_array`; this module glues them, one row
per env (paper eqs. 1, 3 with the perturbation of docs/cartpole.md#disturbances-and-uncertainty
at every RK4 stage). Same floats as the numpy path ``rk4(CartPoleRHS(p, us, ds, ARRAY).f, ...)``
of the native vector env (``tests/test_batched_kernels.py``). The single env runs the same
kernel on a batch of one (:func:`make_stepper`): no second compiled function to load or compile,
and the same floats as its pure-Python ``rk4(CartPoleRHS(p, us, ds).f, ...)``
(``tests/test_cartpole_single_kernel.py``).

Why: the cart-pole runs 10 RK4 sub-steps of 1 ms per 10 ms control step, 40 derivative
evaluations of ~25 numpy calls each: at N = 64 the numpy RK4 is ~80 % of the batched step;
on one env the 40 Python calls of ``f`` are ~60 us of a ~106 us step (~10 us compiled).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from smc_gym import jit
from smc_gym.dynamics import cartpole as cp

#: ``CartPoleRHS`` as numba reads it: ``self.c`` = (sin, cos, g, m l / mt, 1 / mt, 4/3 l, l m / mt, m l, us, ds)
RHSTuple = namedtuple("RHSTuple", ["c"])

F = jit.njit(jit.renamed(cp.CartPoleRHS.f, "cartpole_rhs_f"))
XP = jit.float_backend()


def _f_batch(t, X, U, q):
    """d/dt X for a batch: row i env i (theta, thetadot (rad, rad/s), x_c, x_cdot (m, m/s))
    under the force U[i, 0] (N) at time t[i] (s); q = (K, S): the plant constants K (6, the
    floats of CartPoleRHS.c) and env i's scales S[i] = (us, ds)."""
    K, S = q
    out = np.empty_like(X)
    for i in range(X.shape[0]):
        x = X[i]
        rhs = RHSTuple((XP.sin, XP.cos, K[0], K[1], K[2], K[3], K[4], K[5], S[i, 0], S[i, 1]))
        d = F(rhs, t[i], (x[0], x[1], x[2], x[3]), (U[i, 0],))
        for k in range(4):
            out[i, k] = d[k]
    return out


advance_batch = jit.batch_rk4(_f_batch, "cartpole")


def pack(p: cp.CartPoleParams, us, ds, n: int) -> tuple:
    """(K (6,), S (n, 2)): the constants of ``CartPoleRHS(p, us, ds)`` as the kernel reads
    them; ``us``, ``ds`` floats or (n,) arrays."""
    K = np.array(cp.CartPoleRHS(p, 0.0, 0.0).c[2:8], dtype=np.float64)
    S = np.empty((n, 2))
    S[:, 0], S[:, 1] = us, ds
    return K, S


def make_batch_stepper(p: cp.CartPoleParams, us, ds, n: int, dt: float, n_sub: int):
    """``step(t0, X, u) -> X'`` for the native vector env: X the (4, n) component-first
    states, t0 a float or (n,) times (s), u = [force (N): a float or (n,) array]; ``p`` the
    true parameters, ``us``/``ds`` the stacked episodes' uncertainty and disturbance scales."""
    return jit.BatchStepper(__name__, pack(p, us, ds, n), n, 1, dt, n_sub).step


def make_stepper(p: cp.CartPoleParams, us: float, ds: float, dt: float, n_sub: int):
    """``step(t0, x, u) -> x'`` (lists of 4 floats) for the single env's base step, the same
    floats as ``rk4(CartPoleRHS(p, us, ds).f, t0, x, u, dt, n_sub)``: t0 (s), x = (theta,
    thetadot, x_c, x_cdot) (rad, rad/s, m, m/s), u = [force (N)]; ``p`` the true parameters,
    ``us``/``ds`` the episode's uncertainty and disturbance scales."""
    return Stepper(pack(p, us, ds, 1), dt, n_sub).step


class Stepper:
    """:func:`make_stepper`'s ``step``: :data:`advance_batch` on a batch of one, through arrays
    made once (filling them costs less than making them at every step). An object holding no
    compiled function, so that an env holding it pickles and deep-copies; the kernel is a
    module global, found again on loading."""

    __slots__ = ("qc", "dt", "n_sub", "T", "X", "U")

    def __init__(self, qc: tuple, dt: float, n_sub: int) -> None:
        self.qc, self.dt, self.n_sub = qc, dt, n_sub
        self.T, self.X, self.U = np.empty(1), np.empty((1, 4)), np.empty((1, 1))

    def step(self, t0, x, u):
        T, X, U = self.T, self.X, self.U
        T[0] = t0
        X[0] = x
        U[0, 0] = u[0]
        return advance_batch(T, X, U, self.dt, self.n_sub, self.qc)[0].tolist()
