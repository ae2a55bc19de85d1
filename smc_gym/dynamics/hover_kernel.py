"""Compiled hover plant step (numba): the actuators and the RK4 of
:func:`smc_gym.dynamics.hover.plant_deriv`, for one env (:func:`plant_step`, :class:`Stepper`)
or a batch (:func:`make_batch_stepper`).

Imported only when :func:`smc_gym.jit.enabled` (numba installed, ``SMC_GYM_JIT`` not
``off``). Nothing here restates the plant: numba compiles :func:`~smc_gym.dynamics.hover.
plant_deriv`, :func:`~smc_gym.dynamics.hover.rhs`, :func:`~smc_gym.dynamics.hover.
pulse_torque` and the actuator chain (:func:`~smc_gym.dynamics.hover.allocate`,
:func:`~smc_gym.dynamics.hover.motor_voltages`, :func:`~smc_gym.dynamics.hover.body_torques`)
as they stand (:func:`smc_gym.jit.compiled_copies`, with the compiled float backend) and the
RK4 of :func:`smc_gym.dynamics.integrators.make_rk4_array`; this module glues them. Same
floats as the pure-Python path (``tests/test_jit.py``, ``tests/test_hover_single_kernel.py``).
"""

from __future__ import annotations

import numpy as np

from smc_gym import jit
from smc_gym.dynamics import hover
from smc_gym.dynamics.integrators import make_rk4_array

_C = jit.compiled_copies([hover.plant_deriv, hover.rhs, hover.pulse_torque, hover.allocate, hover.motor_voltages,
                          hover.switched_on, hover.body_torques])
DERIV, ALLOCATE, MOTORS, SWITCHED_ON, BODY = (_C[k] for k in ("plant_deriv", "allocate", "motor_voltages", "switched_on",
                                                               "body_torques"))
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


def _plant_step(t0, x0, x1, x2, x3, x4, x5, a0, a1, a2, a3, p0, p1, p2, p3, A, C, P):
    """One control step of the env's plant from t0 (s): its actuators (mode A[0] = 0: a = the
    torque command (N m); 1: a = the motor voltages (V); 2: a = the plant input itself, tau
    (3, N m) and mass_on), then RK4 over dt = A[11] (s) in n_sub = A[12] sub-steps. x: the
    state (rad, rad/s); p: the previously applied voltages (V); A, C, P: :class:`Stepper`'s
    constants (:func:`make_stepper`; floats and arrays only: numba types them fast). Returns
    (tau (3, N m), mass_on, applied V (4, V), x' (6)), the floats of the env's Python path."""
    mode = A[0]
    if mode == 2.0:
        tp, tt, ty, mass_on = a0, a1, a2, a3
        v0, v1, v2, v3 = p0, p1, p2, p3
    else:
        ln, kf, kt, ys = A[2], A[3], A[4], A[5]
        if mode == 0.0:
            w = ALLOCATE(A[1], a0, a1, a2, ln, kf, kt, ys)
            w0, w1, w2, w3 = w[0], w[1], w[2], w[3]
        else:
            w0, w1, w2, w3 = a0, a1, a2, a3
        v0, v1, v2, v3 = MOTORS(w0, w1, w2, w3, t0, A[6], A[7], int(A[8]), A[9], p0, p1, p2, p3, XP)
        b = BODY(v0, v1, v2, v3, ln, kf, kt, ys)
        tp, tt, ty = b[1], b[2], b[3]
        mass_on = SWITCHED_ON(t0, A[10])
    X = np.empty((1, 6))
    X[0, 0], X[0, 1], X[0, 2], X[0, 3], X[0, 4], X[0, 5] = x0, x1, x2, x3, x4, x5
    U = np.empty((1, 4))
    U[0, 0], U[0, 1], U[0, 2], U[0, 3] = tp, tt, ty, mass_on
    q = (C[0], C[1], C[2], C[3], C[4], C[5], C[6], C[7], C[8], C[9] != 0.0, C[10], P[0], P[1], P[2], P[3], P[4], P[5])
    y = _rows(t0, X, U, A[11], int(A[12]), q)[0]
    return tp, tt, ty, mass_on, v0, v1, v2, v3, y[0], y[1], y[2], y[3], y[4], y[5]


plant_step = jit.njit(_plant_step)


def make_stepper(q: tuple, act: tuple, dt: float, n_sub: int):
    """The env's compiled step (a :class:`Stepper`): q = the episode's plant_constants
    (floats, pulse tuples), act = the actuator constants (mode 0 torque / 1 voltage command,
    T_cmd (N), l (m), Kf (N/V), Kt (N m/V), yaw_sign, voltage limit (V), motor-off time (s),
    failed motor (0..3), lag (-1: none), added-mass time (s); inf: never / no clip); dt (s),
    n_sub: the control period and its RK4 sub-steps."""
    C = np.array([float(v) for v in q[:11]])  # the pushes flag as 1.0 / 0.0
    P = np.array([[float(v) for v in a] for a in q[11:]])  # (6, n_pulses), C-contiguous rows
    A = np.array([float(v) for v in (*act, dt, n_sub)])
    return Stepper(A, C, P)


class Stepper:
    """The env's compiled plant step: ``step_actuated(t0, x, a, aux) -> (x', u, aux')`` runs
    the env's ``_actuate`` and the RK4 of the plant in one :func:`plant_step` call (the base
    env's one-call integration, :meth:`smc_gym.envs.base.SMCEnv._integrate`); ``stepper(t0, x,
    u) -> x'`` (lists) integrates the plant alone under a given
    :class:`~smc_gym.dynamics.hover.PlantInput`.

    An object (no compiled function inside), so that an env holding it pickles; the compiled
    kernels are module globals, found again on loading."""

    __slots__ = ("A", "A_plant", "C", "P", "voltage")

    def __init__(self, A, C, P) -> None:
        self.A, self.C, self.P = A, C, P
        self.A_plant = A.copy()
        self.A_plant[0] = 2.0
        self.voltage = bool(A[0] == 1.0)

    def step_actuated(self, t0, x, a, aux):
        """``(x', u, aux')``: the env's actuators and the plant's RK4 from the state list x."""
        r = plant_step(t0, x[0], x[1], x[2], x[3], x[4], x[5], a[0], a[1], a[2], a[3] if self.voltage else 0.0,
                       aux[6], aux[7], aux[8], aux[9], self.A, self.C, self.P)
        u = hover.PlantInput(r[:3])
        u.mass_on = r[3]
        return list(r[8:]), u, [aux[0], aux[1], aux[2], aux[3], aux[4], aux[5], r[4], r[5], r[6], r[7]]

    def __call__(self, t0, x, u):
        r = plant_step(t0, x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1], u[2], u.mass_on, 0.0, 0.0, 0.0, 0.0,
                       self.A_plant, self.C, self.P)
        return list(r[8:])
