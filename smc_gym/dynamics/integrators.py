"""Fixed-step RK4 with physics sub-steps under the control period (control held, ZOH).

The integrator works on a list of state components (floats for one env, ``(N,)`` arrays for
a batch). For speed the stage arithmetic is unrolled per state dimension: Python's zip and
list comprehensions cost more than the arithmetic for a 4- or 6-state plant, so
:func:`rk4` generates (once per dimension, cached) a function with one local variable per
component. The arithmetic is the classical RK4 and is the same for floats and arrays.
:func:`make_rk4_array` is the same RK4 over a 2-D float array, in a form numba compiles
(the optional kernels of :mod:`smc_gym.jit`), giving the same floats.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache

import numpy as np

Deriv = Callable[[float, Sequence, Sequence], Sequence]


@cache
def _unrolled(n: int) -> Callable:
    xs = [f"x{i}" for i in range(n)]
    k = lambda s: [f"{s}{i}" for i in range(n)]  # noqa: E731
    k1, k2, k3, k4 = k("a"), k("b"), k("c"), k("d")
    tup = lambda names: "(" + ", ".join(names) + ",)"  # noqa: E731
    src = [
        "def rk4_unrolled(f, t, x, u, dt, n_sub):",
        "    h = dt / n_sub",
        "    h2 = 0.5 * h",
        "    h6 = h / 6.0",
        f"    {', '.join(xs)}, = x",
        "    for j in range(n_sub):",
        "        ti = t + j * h",
        "        tm = ti + h2",
        f"        {', '.join(k1)}, = f(ti, {tup(xs)}, u)",
        f"        {', '.join(k2)}, = f(tm, {tup([f'{a} + h2 * {b}' for a, b in zip(xs, k1)])}, u)",
        f"        {', '.join(k3)}, = f(tm, {tup([f'{a} + h2 * {b}' for a, b in zip(xs, k2)])}, u)",
        f"        {', '.join(k4)}, = f(ti + h, {tup([f'{a} + h * {b}' for a, b in zip(xs, k3)])}, u)",
    ]
    for i in range(n):
        src.append(f"        x{i} = x{i} + h6 * ({k1[i]} + 2.0 * {k2[i]} + 2.0 * {k3[i]} + {k4[i]})")
    src.append(f"    return [{', '.join(xs)}]")
    ns: dict = {}
    exec("\n".join(src), ns)  # noqa: S102 - generated from integers only
    return ns["rk4_unrolled"]


def rk4(f: Deriv, t: float, x: Sequence, u: Sequence, dt: float, n_sub: int = 1) -> list:
    """Advance ``x`` from ``t`` to ``t + dt`` with ``n_sub`` classical RK4 steps.

    ``f(t, x, u)`` returns the derivative components; ``u`` is held over the interval, while
    ``f`` sees the stage time and stage state, so time- and state-dependent disturbances are
    evaluated inside every RK4 stage.
    """
    return _unrolled(len(x))(f, t, x, u, dt, n_sub)


def make_rk4_array(f: Callable) -> Callable:
    """:func:`rk4` on 2-D float arrays, for a derivative ``f(t, x, u, q)`` of x's shape.

    Returns ``rk4_array(t, x, u, dt, n_sub, q)``: ``x`` is ``(rows, dims)`` (e.g. one row per
    follower, so that ``f`` can share functions of t across rows), ``u`` is held and ``q``
    (the model's constants) passed through. Written so that numba compiles it with ``f``
    bound (:mod:`smc_gym.dynamics.usv_kernel`, :mod:`smc_gym.dynamics.hover_kernel`; ``t``
    may be an array of per-row times). Call the compiled closure from a plain compiled
    function, never from Python: numba keys a closure's disk cache by its cells, and a cell
    holding a compiled ``f`` pickles with a per-process id, so a closure called from Python
    would recompile in every process (the plain caller's cached code includes it). The
    stage arithmetic is :func:`rk4`'s in the same order, so both give the same floats (a test
    checks it bit for bit).
    """

    def rk4_array(t, x, u, dt, n_sub, q):
        h = dt / n_sub
        h2 = 0.5 * h
        h6 = h / 6.0
        y = x.copy()
        m, n = y.shape
        z = np.empty_like(y)
        for j in range(n_sub):
            ti = t + j * h
            tm = ti + h2
            a = f(ti, y, u, q)
            for r in range(m):
                for i in range(n):
                    z[r, i] = y[r, i] + h2 * a[r, i]
            b = f(tm, z, u, q)
            for r in range(m):
                for i in range(n):
                    z[r, i] = y[r, i] + h2 * b[r, i]
            c = f(tm, z, u, q)
            for r in range(m):
                for i in range(n):
                    z[r, i] = y[r, i] + h * c[r, i]
            d = f(ti + h, z, u, q)
            for r in range(m):
                for i in range(n):
                    y[r, i] = y[r, i] + h6 * (a[r, i] + 2.0 * b[r, i] + 2.0 * c[r, i] + d[r, i])
        return y

    return rk4_array
