"""Fossen 3-DOF surface vessel (docs/usv.md#frames-and-state, docs/usv.md#dynamics,
docs/usv.md#disturbances-and-uncertainty).

Frames (NED): x north, y east, yaw psi from north, positive clockwise seen from above; body
frame x forward (surge u), y starboard (sway v), yaw rate r. psi is never wrapped.

Body-frame simulator (docs/usv.md#dynamics, "recommended")::

    etadot = R(psi) nu
    M nudot = tau + tau_w(t) - C(nu) nu - Dbar nu - Deltad(nu)                  (paper eqs. 1-2)

    M    = [[m11,0,0],[0,m22,m23],[0,m32,m33]],  Dbar = [[d11,0,0],[0,d22,d23],[0,d32,d33]]
    C    = [[0,0,c13],[0,0,c23],[-c13,-c23,0]],  c13 = -m22 v - (m23+m32) r / 2,  c23 = m11 u

Inertial-frame nominal model used by the controllers (paper eq. 4-5; restored in docs/usv.md#dynamics)::

    M_eta etaddot + N(eta, etadot) = taubar + rho,   M_eta = R M R^T,   taubar = R tau
    N = R n(nu),  n(nu) = (C(nu) + Dbar - r M S) nu,   S = [[0,-1,0],[1,0,0],[0,0,0]]
    M_eta^-1 = R M^-1 R^T,   d/dt M_eta^-1 = r R (S M^-1 - M^-1 S) R^T
    Ndot = R [ r S n(nu) + J_n(nu) nudot ],   nudot = R^T etaddot - r S nu

Every function is written over components with a backend ``xp`` (floats, or ``(N,)`` arrays:
one entry per follower and/or per env of a batch); vectors are sequences of 3 components
(the helpers return tuples: numba keeps those on the stack when it compiles a law).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from smc_gym.backend import SCALAR

DELTAD_MODES = ("vector", "diag-matrix", "off")
_DMODE = {"off": 0, "vector": 1, "diag-matrix": 2}


@dataclass(frozen=True)
class USVParams:
    """Nominal vessel parameters of the paper (docs/usv.md#dynamics; m23 = m32 = d23 = d32 = 0
    [C])."""

    m11: float = 200.0  # surge mass incl. added mass (kg)
    m22: float = 250.0  # sway mass incl. added mass (kg)
    m33: float = 80.0  # yaw inertia incl. added inertia (kg m^2)
    m23: float = 0.0  # sway-yaw coupling (kg m)
    m32: float = 0.0  # yaw-sway coupling (kg m)
    d11: float = 70.0  # linear surge damping (kg/s)
    d22: float = 100.0  # linear sway damping (kg/s)
    d33: float = 50.0  # linear yaw damping (kg m^2/s)
    d23: float = 0.0  # sway-yaw damping coupling (kg m/s)
    d32: float = 0.0  # yaw-sway damping coupling (kg m/s)

    @property
    def det(self) -> float:
        """Determinant of the sway-yaw block of M (kg^2 m^2)."""
        return self.m22 * self.m33 - self.m23 * self.m32

    # derived once per instance (cached: the rhs reads them 40 times per control step)
    @functools.cached_property
    def minv_block(self) -> tuple[float, float, float, float]:
        """Inverse of the sway-yaw block [[m22, m23], [m32, m33]] of M, row-major (1/kg, 1/(kg m), 1/(kg m^2))."""
        d = self.det
        return (self.m33 / d, -self.m23 / d, -self.m32 / d, self.m22 / d)

    @functools.cached_property
    def m_avg(self) -> float:
        """(m23 + m32) / 2 (kg m), the coupling term of c13."""
        return 0.5 * (self.m23 + self.m32)


def deltad_mode_code(mode: str) -> int:
    """0 off, 1 vector (default reading), 2 diag-matrix (docs/usv.md#disturbances-and-uncertainty,
    docs/usv.md#uncertain-damping)."""
    return _DMODE[mode]


# ------------------------------------------------------------------ disturbances
# (docs/usv.md#disturbances-and-uncertainty)
def wave(t, ds, sin, cos) -> tuple:
    """tau_w(t) times ``ds`` in the body frame (N, N, N m), literal reading of
    docs/usv.md#disturbances-and-uncertainty, judgement call.

    ``sin`` and ``cos`` are those of the time's backend (math for a float time, numpy for
    per-env times, compiled ones in :mod:`smc_gym.dynamics.usv_kernel`).
    """
    return (
        ds * (100.0 + 50.0 * sin(0.02 * t) * cos(t)),
        ds * (200.0 + 50.0 * sin(0.03 * t) * cos(0.8 * t)),
        ds * (50.0 * cos(0.01 * t)),
    )


def tau_w(t, xp=SCALAR) -> list:
    """Environmental disturbance in the body frame (N, N, N m), literal reading [A]."""
    return list(wave(t, 1.0, xp.sin, xp.cos))


def delta_d(u, v, r, mode: int = 1, xp=SCALAR) -> list:
    """Uncertain damping force Deltad(nu) (N, N, N m); enters as -Deltad
    (docs/usv.md#disturbances-and-uncertainty) [A].

    mode 1 (vector): [20 - 0.3 u v^2 + 0.4 v^2 r, 0.1 u v, 0.2 u r^2 + 0.3 u r v^3];
    mode 2 (diag-matrix): diag(those rows) nu; mode 0: zero. (:func:`deriv` inlines it.)
    """
    if mode == 0:
        z = u * 0.0
        return [z, z, z]
    v2 = v * v
    d0 = 20.0 - 0.3 * u * v2 + 0.4 * v2 * r
    d1 = 0.1 * u * v
    d2 = 0.2 * u * r * r + 0.3 * u * r * v2 * v
    if mode == 2:
        return [d0 * u, d1 * v, d2 * r]
    return [d0, d1, d2]


# ------------------------------------------------------------------------------ plant rhs
def model_constants(p: USVParams, ds=1.0, dmode: int = 1) -> tuple:
    """The constants :func:`deriv` reads, as one flat tuple ``q``.

    (m11, m22, m_avg, d11, d22, d23, d32, d33, i22, i23, i32, i33, 1/m11, ds, dmode) with
    i.. the inverse sway-yaw block of M; ``ds`` a float or an ``(N,)`` array (per env),
    ``dmode`` the Deltad reading code (:func:`deltad_mode_code`) as a float.
    """
    i22, i23, i32, i33 = p.minv_block
    return (p.m11, p.m22, p.m_avg, p.d11, p.d22, p.d23, p.d32, p.d33, i22, i23, i32, i33, 1.0 / p.m11, ds,
            float(dmode))


def deriv(x, c, s, tau, w, q) -> tuple:
    """d/dt of x = [x, y, psi, u, v, r] (m, m, rad, m/s, m/s, rad/s): the plant's equations.

    Body-frame Fossen model of docs/usv.md#dynamics (paper eqs. 1-2): nudot = M^-1 (tau + tau_w -
    C(nu) nu - Dbar nu - ds Deltad(nu)), etadot = R(psi) nu, with c = cos psi, s = sin psi,
    w = ds tau_w(t) (:func:`wave`) and q = :func:`model_constants`. Plain arithmetic only, so
    the one copy serves floats, ``(N,)`` arrays and the compiled kernel alike.
    """
    m11, m22, m_avg, d11, d22, d23, d32, d33, i22, i23, i32, i33, inv_m11, ds, dmode = q
    u, v, r = x[3], x[4], x[5]
    k = m22 * v + m_avg * r  # -c13 = m22 v + (m23 + m32) r / 2
    f0 = tau[0] + w[0] + k * r - d11 * u
    f1 = tau[1] + w[1] - m11 * u * r - d22 * v - d23 * r
    f2 = tau[2] + w[2] - k * u + m11 * u * v - d32 * v - d33 * r
    if dmode:  # Deltad(nu), inlined (see delta_d)
        v2 = v * v
        e0 = 20.0 - 0.3 * u * v2 + 0.4 * v2 * r
        e1 = 0.1 * u * v
        e2 = 0.2 * u * r * r + 0.3 * u * r * v2 * v
        if dmode == 2:
            e0, e1, e2 = e0 * u, e1 * v, e2 * r
        f0 = f0 - ds * e0
        f1 = f1 - ds * e1
        f2 = f2 - ds * e2
    return (c * u - s * v, s * u + c * v, r, f0 * inv_m11, i22 * f1 + i23 * f2, i32 * f1 + i33 * f2)


def rhs(t, x, tau, p: USVParams, ds: float = 1.0, dmode: int = 1, xp=SCALAR, tp=None) -> tuple:
    """d/dt of x = [x, y, psi, u, v, r] under body-frame tau at time t (s).

    ``ds`` scales tau_w and Deltad (``disturbance_scale``), ``dmode`` is the Deltad reading
    (:func:`deltad_mode_code`). ``tp`` is the backend for functions of ``t`` alone (defaults
    to ``xp``; SCALAR when all followers share one float time). One evaluation of
    :func:`make_rhs` (a test checks it against the matrix form).
    """
    return make_rhs(p, ds, dmode, xp, xp if tp is None else tp, memo=False)(t, x, tau)


def make_rhs(p: USVParams, ds: float = 1.0, dmode: int = 1, xp=SCALAR, tp=SCALAR, memo: bool = True):
    """The plant's right-hand side ``f(t, x, tau)`` (:func:`deriv`) with the constants bound once.

    tau_w depends on t only and is the same for every follower, while RK4 evaluates it 40
    times per follower per control step at only 2 n_sub + 1 distinct stage times: with
    ``memo`` (float times only) ``f.cache`` keeps those values, keyed by the stage time and
    cleared by the env at every control step, so all followers share them. ``ds`` may be an
    ``(N,)`` array that the caller updates in place (read at every call). ``f`` is a
    ``functools.partial`` of a module-level function (so an env holding it pickles).
    """
    cache: dict = {}
    q = model_constants(p, ds, dmode)
    if memo:
        f = functools.partial(_rhs_memo, xp.sin, xp.cos, tp.sin, tp.cos, q, ds, cache)
    else:
        f = functools.partial(_rhs_plain, xp.sin, xp.cos, tp.sin, tp.cos, q, ds)
    f.cache = cache
    return f


def _rhs_memo(sin, cos, tsin, tcos, q, ds, cache, t, x, tau):
    """:func:`make_rhs`'s ``f`` with tau_w memoised per stage time in ``cache``."""
    w = cache.get(t)
    if w is None:
        w = cache[t] = wave(t, ds, tsin, tcos)
    psi = x[2]
    return deriv(x, cos(psi), sin(psi), tau, w, q)


def _rhs_plain(sin, cos, tsin, tcos, q, ds, t, x, tau):
    """:func:`make_rhs`'s ``f`` without the memo."""
    w = wave(t, ds, tsin, tcos)
    psi = x[2]
    return deriv(x, cos(psi), sin(psi), tau, w, q)


def accel(c, s, nudot, nu) -> list:
    """etaddot = R nudot + r R S nu (c = cos psi, s = sin psi), docs/usv.md#dynamics."""
    ud, vd, rd = nudot
    u, v, r = nu
    return [c * ud - s * vd - r * (s * u + c * v), s * ud + c * vd + r * (c * u - s * v), rd]


# ------------------------------------------------------- small vector helpers (components)
def rot(c, s, w) -> tuple:
    """R(psi) w."""
    return (c * w[0] - s * w[1], s * w[0] + c * w[1], w[2])


def rot_t(c, s, w) -> tuple:
    """R(psi)^T w."""
    return (c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2])


def m_mul(p: USVParams, w) -> tuple:
    """M w."""
    return (p.m11 * w[0], p.m22 * w[1] + p.m23 * w[2], p.m32 * w[1] + p.m33 * w[2])


def minv_mul(p: USVParams, w) -> tuple:
    """M^-1 w."""
    idet = 1.0 / p.det
    return (w[0] / p.m11, (p.m33 * w[1] - p.m23 * w[2]) * idet, (p.m22 * w[2] - p.m32 * w[1]) * idet)


def s_mul(w) -> tuple:
    """S w = [-w1, w0, 0]."""
    return (-w[1], w[0], w[0] * 0.0)


def c_mul(p: USVParams, nu, w) -> tuple:
    """C(nu) w (Fossen form, docs/usv.md#dynamics)."""
    c13 = -p.m22 * nu[1] - 0.5 * (p.m23 + p.m32) * nu[2]
    c23 = p.m11 * nu[0]
    return (c13 * w[2], c23 * w[2], -c13 * w[0] - c23 * w[1])


def dbar_mul(p: USVParams, w) -> tuple:
    """Dbar w."""
    return (p.d11 * w[0], p.d22 * w[1] + p.d23 * w[2], p.d32 * w[1] + p.d33 * w[2])


# ------------------------------------------------------- inertial-frame nominal model
def n_body(p: USVParams, nu) -> tuple:
    """n(nu) = (C(nu) + Dbar - r M S) nu, so that N(eta, etadot) = R n(nu) (N, N, N m)."""
    cn = c_mul(p, nu, nu)
    dn = dbar_mul(p, nu)
    ms = m_mul(p, s_mul(nu))
    r = nu[2]
    return (cn[0] + dn[0] - r * ms[0], cn[1] + dn[1] - r * ms[1], cn[2] + dn[2] - r * ms[2])


def jn_mul(p: USVParams, nu, w) -> tuple:
    """J_n(nu) w, the directional derivative of n: C(nu) w + C(w) nu + Dbar w - r M S w - w_r M S nu."""
    a = c_mul(p, nu, w)
    b = c_mul(p, w, nu)
    d = dbar_mul(p, w)
    e = m_mul(p, s_mul(w))
    f = m_mul(p, s_mul(nu))
    r, wr = nu[2], w[2]
    return (a[0] + b[0] + d[0] - r * e[0] - wr * f[0], a[1] + b[1] + d[1] - r * e[1] - wr * f[1],
            a[2] + b[2] + d[2] - r * e[2] - wr * f[2])


def m_eta_mul(p: USVParams, c, s, w) -> tuple:
    """M_eta w = R M R^T w."""
    return rot(c, s, m_mul(p, rot_t(c, s, w)))


def m_eta_inv_mul(p: USVParams, c, s, w) -> tuple:
    """M_eta^-1 w = R M^-1 R^T w."""
    return rot(c, s, minv_mul(p, rot_t(c, s, w)))


def m_eta_inv_dot_mul(p: USVParams, c, s, r, w) -> tuple:
    """(d/dt M_eta^-1) w = r R (S M^-1 - M^-1 S) R^T w."""
    q = rot_t(c, s, w)
    a = s_mul(minv_mul(p, q))
    b = minv_mul(p, s_mul(q))
    return rot(c, s, [r * (a[0] - b[0]), r * (a[1] - b[1]), r * (a[2] - b[2])])


def n_eta(p: USVParams, c, s, nu) -> tuple:
    """N(eta, etadot) = C_eta etadot + Dbar_eta etadot = R n(nu)."""
    return rot(c, s, n_body(p, nu))


def n_eta_dot(p: USVParams, c, s, nu, etaddot) -> tuple:
    """dN/dt = R [ r S n(nu) + J_n(nu) nudot ] with nudot = R^T etaddot - r S nu."""
    r = nu[2]
    q = rot_t(c, s, etaddot)
    nudot = [q[0] + r * nu[1], q[1] - r * nu[0], q[2]]
    sn = s_mul(n_body(p, nu))
    jn = jn_mul(p, nu, nudot)
    return rot(c, s, [r * sn[0] + jn[0], r * sn[1] + jn[1], r * sn[2] + jn[2]])
