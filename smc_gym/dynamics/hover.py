"""Quanser 3-DOF Hover attitude (docs/hover.md#frames-states-and-units,
docs/hover.md#dynamics, docs/hover.md#disturbances-uncertainty-and-measurement).

State x = [phi, theta, psi, phidot, thetadot, psidot] (rad, rad/s): ZYX Euler angles, Xb to
the front motor, Yb to the right motor, Zb down (aeronautical / NED). Body rates
omega = Psi(Theta) Thetadot. The Euler-Lagrange model of paper eqs. 1, 3, 4:

    Thetaddot = M^-1 [ Psi^T Gamma_b - C(Theta, Thetadot) Thetadot + Gamma_ext ]
    M = Psi^T J Psi,   C = Psi^T J Psidot - Psi^T sk(J Psi Thetadot) Psi

so that ``C Thetadot = Psi^T (J Psidot Thetadot + omega x J omega)``
(docs/hover.md#equations-of-motion). Gamma_b is the body torque of the propellers plus the gravity
torque of an added point mass ( docs/hover.md#added-mass); Gamma_ext a generalized torque in Euler
coordinates (enters as printed). The 3x3 system is solved by Cramer's rule over components (M12 = 0
in both mass-matrix modes).

``m22_printed = 1`` selects the printed M22 = Jyy s^2(phi) + Jzz c^2(phi)
(docs/hover.md#mass-matrix-entries), which contradicts the paper's own M = Psi^T J Psi; the default
0 is the exact entry Jyy c^2(phi) + Jzz s^2(phi). C is the same in both modes.

Actuators (paper eq. 2, reconstructed, docs/hover.md#thrust-and-torque-allocation): V = [V1 back, V2
right, V3 front, V4 left]

    T = Kf (V1 + V2 + V3 + V4),  tau_phi = l Kf (V4 - V2),  tau_theta = l Kf (V3 - V1),
    tau_psi = yaw_sign Kt (V1 - V2 + V3 - V4).

Everything hot is written over components with a backend ``xp`` (floats or (N,) arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from smc_gym.backend import SCALAR

# Quanser 3 DOF Hover User Manual, Table 2.2 (docs/hover.md#parameters)
KF_MANUAL = 0.1188  # thrust per volt (N/V)
KT_MANUAL = 0.0036  # yaw torque per volt (N m/V)
# paper Table 1 (not consistent with volts; docs/hover.md#parameters, selectable as "paper_table1")
KF_TABLE1 = 2.98e-6
KT_TABLE1 = 1.14e-7
V_RATING = 24.0  # Quanser motor input rating (V)


@dataclass(frozen=True)
class HoverParams:
    """Nominal model of the rig (paper Table 1 with the manual's Kf, Kt;
    docs/hover.md#parameters)."""

    Jxx: float = 0.0552  # roll inertia (kg m^2)
    Jyy: float = 0.0552  # pitch inertia (kg m^2)
    Jzz: float = 0.1104  # yaw inertia (kg m^2)
    l: float = 0.1969  # pivot-to-motor distance (m)
    Kf: float = KF_MANUAL  # thrust factor (N/V)
    Kt: float = KT_MANUAL  # yaw (drag) torque factor (N m/V)
    yaw_sign: float = 1.0  # +1: the front/back pair gives +tau_psi (docs/hover.md#thrust-and-torque-allocation, chosen)
    m22_printed: float = 0.0  # 1.0: printed M22 (docs/hover.md#mass-matrix-entries); 0.0: exact Psi^T J Psi
    bias_voltage: float = 0.0  # allocation operating point: T_cmd = 4 Kf bias_voltage (V)
    m: float = 2.85  # moving mass (kg), not used by the attitude model
    g: float = 9.81  # gravity (m/s^2)

    @property
    def J(self) -> tuple[float, float, float]:  # (kg m^2)
        return (self.Jxx, self.Jyy, self.Jzz)


# --------------------------------------------------------------------------- kinematics
def psi_matrix(phi, theta, xp=SCALAR) -> list:
    """Psi(Theta) (omega = Psi Thetadot) as a 3x3 list of rows."""
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    return [[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]]


def psi_dot_matrix(phi, theta, phid, thetad, xp=SCALAR) -> list:
    """d/dt Psi(Theta) as a 3x3 list of rows (docs/hover.md#equations-of-motion)."""
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    return [
        [0.0, 0.0, -ct * thetad],
        [0.0, -sp * phid, cp * ct * phid - sp * st * thetad],
        [0.0, -cp * phid, -sp * ct * phid - cp * st * thetad],
    ]


def mass_matrix(phi, theta, Jxx, Jyy, Jzz, m22_printed=0.0, xp=SCALAR) -> list:
    """M(Theta) as a 3x3 list of rows (docs/hover.md#mass-matrix-entries; ``m22_printed`` 1 =
    printed M22)."""
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    s2, c2 = sp * sp, cp * cp
    m22 = (1.0 - m22_printed) * (Jyy * c2 + Jzz * s2) + m22_printed * (Jyy * s2 + Jzz * c2)
    m13 = -Jxx * st
    m23 = (Jyy - Jzz) * sp * cp * ct
    m33 = Jxx * st * st + ct * ct * (Jyy * s2 + Jzz * c2)
    return [[Jxx, 0.0 * phi, m13], [0.0 * phi, m22, m23], [m13, m23, m33]]


def coriolis_matrix(x, Jxx, Jyy, Jzz, xp=SCALAR) -> list:
    """C(Theta, Thetadot) = Psi^T J Psidot - Psi^T sk(J Psi Thetadot) Psi (3x3 rows; for tests)."""
    phi, theta, _, phid, thetad, psid = x
    P = psi_matrix(phi, theta, xp)
    Pd = psi_dot_matrix(phi, theta, phid, thetad, xp)
    J = (Jxx, Jyy, Jzz)
    w = [P[i][0] * phid + P[i][1] * thetad + P[i][2] * psid for i in range(3)]
    b1, b2, b3 = J[0] * w[0], J[1] * w[1], J[2] * w[2]
    sk = [[0.0, -b3, b2], [b3, 0.0, -b1], [-b2, b1, 0.0]]
    JPd = [[J[i] * Pd[i][j] for j in range(3)] for i in range(3)]
    skP = [[sum(sk[i][k] * P[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    A = [[JPd[i][j] - skP[i][j] for j in range(3)] for i in range(3)]
    return [[sum(P[k][i] * A[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def coriolis_times_rate(x, Jxx, Jyy, Jzz, xp=SCALAR) -> list:
    """C(Theta, Thetadot) Thetadot = Psi^T (J Psidot Thetadot + omega x J omega) (N m)."""
    phi, theta, _, phid, thetad, psid = x
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    w1 = phid - st * psid
    w2 = cp * thetad + sp * ct * psid
    w3 = -sp * thetad + cp * ct * psid
    b1 = -Jxx * ct * thetad * psid + (Jzz - Jyy) * w2 * w3
    b2 = Jyy * (-sp * phid * thetad + (cp * ct * phid - sp * st * thetad) * psid) + (Jxx - Jzz) * w3 * w1
    b3 = Jzz * (-cp * phid * thetad - (sp * ct * phid + cp * st * thetad) * psid) + (Jyy - Jxx) * w1 * w2
    return [b1, cp * b2 - sp * b3, -st * b1 + sp * ct * b2 + cp * ct * b3]


def solve_mass(phi, theta, Jxx, Jyy, Jzz, m22_printed, r1, r2, r3, xp=SCALAR) -> list:
    """M(Theta)^-1 r by Cramer's rule over components (M symmetric, M12 = 0)."""
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    s2, c2 = sp * sp, cp * cp
    a = Jxx
    b = (1.0 - m22_printed) * (Jyy * c2 + Jzz * s2) + m22_printed * (Jyy * s2 + Jzz * c2)
    e = -Jxx * st
    f = (Jyy - Jzz) * sp * cp * ct
    c = Jxx * st * st + ct * ct * (Jyy * s2 + Jzz * c2)
    A11 = b * c - f * f
    A12 = e * f
    A13 = -b * e
    A22 = a * c - e * e
    A23 = -a * f
    A33 = a * b
    inv = 1.0 / (a * A11 + e * A13)
    return [
        (A11 * r1 + A12 * r2 + A13 * r3) * inv,
        (A12 * r1 + A22 * r2 + A23 * r3) * inv,
        (A13 * r1 + A23 * r2 + A33 * r3) * inv,
    ]


# -------------------------------------------------------------------------- plant rhs
def rhs(x, tau, gext, Jxx, Jyy, Jzz, magl=0.0, m22_printed=0.0, xp=SCALAR) -> tuple:
    """State derivative (Euler-Lagrange form, paper eqs. 1, 3, 4;
    docs/hover.md#equations-of-motion).

    Args:
        x: [phi, theta, psi, phidot, thetadot, psidot] (rad, rad/s).
        tau: propeller body torque [tau_phi, tau_theta, tau_psi] (N m).
        gext: Gamma_ext, generalized torque in Euler coordinates (N m).
        Jxx, Jyy, Jzz: true principal inertias (kg m^2).
        magl: m_a g l of an attached point mass at (l, 0, 0) (N m; 0 = no mass): adds the
            body gravity torque m_a g l [0, -c(phi) c(theta), s(phi) c(theta)]
            (docs/hover.md#added-mass).
        m22_printed: 0 exact M, 1 printed M22 (docs/hover.md#mass-matrix-entries).
    """
    phi, theta, _, phid, thetad, psid = x
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    cpct, spct = cp * ct, sp * ct
    # omega = Psi Thetadot; Psidot Thetadot = (-ct thd psid, -a2, -a3)
    w1 = phid - st * psid
    w2 = cp * thetad + spct * psid
    w3 = cpct * psid - sp * thetad
    pt = phid * thetad
    a2 = sp * pt - (cpct * phid - sp * st * thetad) * psid
    a3 = cp * pt + (spct * phid + cp * st * thetad) * psid
    dyz = Jyy - Jzz
    # q = Gamma_b - beta, beta = J Psidot Thetadot + omega x J omega  (C Thetadot = Psi^T beta)
    q1 = tau[0] + Jxx * ct * thetad * psid + dyz * w2 * w3
    q2 = tau[1] - magl * cpct + Jyy * a2 + (Jzz - Jxx) * w3 * w1
    q3 = tau[2] + magl * spct + Jzz * a3 + (Jxx - Jyy) * w1 * w2
    # r = Psi^T (Gamma_b - beta) + Gamma_ext
    r1 = q1 + gext[0]
    r2 = cp * q2 - sp * q3 + gext[1]
    r3 = spct * q2 + cpct * q3 - st * q1 + gext[2]
    # M entries (M12 = 0): b = M22, e = M13, f = M23, c = M33; then Cramer
    s2 = sp * sp
    c2 = cp * cp
    b = Jzz + dyz * (c2 + m22_printed * (s2 - c2))
    e = -Jxx * st
    f = dyz * sp * cpct
    c = Jxx * st * st + ct * ct * (Jzz + dyz * s2)
    A11 = b * c - f * f
    A12 = e * f
    A13 = -b * e
    af = Jxx * f
    inv = 1.0 / (Jxx * A11 + e * A13)
    return (
        phid,
        thetad,
        psid,
        (A11 * r1 + A12 * r2 + A13 * r3) * inv,
        (A12 * r1 + (Jxx * c - e * e) * r2 - af * r3) * inv,
        (A13 * r1 - af * r2 + Jxx * b * r3) * inv,
    )


def plant_deriv(t, x, tau, mass_on, q, xp=SCALAR) -> tuple:
    """The env's plant: :func:`rhs` with the step's added-mass decision and the pushes.

    ``tau``: body torque (N m); ``mass_on``: 1.0 while the added mass is attached (decided
    once per step, docs/hover.md#added-mass), else 0.0; ``q`` = :func:`plant_constants`.
    Gamma_ext(t) is the pushes (:func:`pulse_torque`, evaluated at the stage time t) plus the
    constant bias. With ``mass_on = 0`` the inertias and gravity term are exactly those without a
    mass.
    """
    Jx, Jy, Jz, dJ, magl, m22p, b0, b1, b2, pushes, width, t0, c0, s0, ar, ap, ay = q
    if pushes:
        p = pulse_torque(t, t0, c0, s0, ar, ap, ay, width, xp)
        g = (p[0] + b0, p[1] + b1, p[2] + b2)
    else:
        g = (b0, b1, b2)
    return rhs(x, tau, g, Jx, Jy + mass_on * dJ, Jz + mass_on * dJ, mass_on * magl, m22p, xp)


class PlantInput(list):
    """The body torque [tau_phi, tau_theta, tau_psi] (N m) the applied voltages produce.

    A list (so it is exactly what ``info["control"]`` reports, 3 values) that also carries
    the step's event decision ``mass_on`` (0/1, decided from t_k in the env's ``_actuate``)
    into the derivative closure: RK4 evaluates the closure at stage times, which cannot tell
    t_k + dt of step k from t_(k+1) of step k+1.
    """

    __slots__ = ("mass_on",)


class PlantRHS:
    """:func:`plant_deriv` with the episode's constants bound: ``PlantRHS(q, xp).f(t, x, u)``,
    u the env's plant input (3 torques with the step's ``mass_on`` as an attribute).

    An object, not a closure, so that an env holding ``f`` pickles and deep-copies.
    """

    __slots__ = ("q", "xp")

    def __init__(self, q: tuple, xp=SCALAR) -> None:
        self.q, self.xp = q, xp

    def f(self, t, x, u):
        return plant_deriv(t, x, u, u.mass_on, self.q, self.xp)


def plant_constants(Jxx, Jyy, Jzz, dJ, magl, m22_printed, gext, pushes, width, t0, c0, s0, a_roll, a_pitch,
                    a_yaw) -> tuple:
    """The flat constants ``q`` of :func:`plant_deriv`: true inertias (kg m^2), the added
    mass's inertia dJ (kg m^2) and gravity scale magl (N m), the M22 reading, the constant
    Gamma_ext bias (3, N m), the pushes flag, the pulse width (s) and the pulses as
    :func:`pulse_torque` takes them (floats, or ``(N,)`` arrays for a batch); one dummy
    pulse when there are none, so that compiled code never sees an empty sequence."""
    pulses = (t0, c0, s0, a_roll, a_pitch, a_yaw)
    if len(t0) == 0:
        pulses = ((0.0,),) * 6
    return (Jxx, Jyy, Jzz, dJ, magl, m22_printed, gext[0], gext[1], gext[2], pushes, width, *pulses)


def rhs_body_rate(x, tau, gext, Jxx, Jyy, Jzz, magl=0.0, xp=SCALAR) -> tuple:
    """The same dynamics in body rates (exact M only; docs/hover.md#equations-of-motion, for the
    identity test).

    omega = Psi Thetadot, omegadot = J^-1 (Gamma_b + Psi^-T Gamma_ext - omega x J omega),
    Thetaddot = Psi^-1 (omegadot - Psidot Thetadot).
    """
    phi, theta, _, phid, thetad, psid = x
    sp, cp, st, ct = xp.sin(phi), xp.cos(phi), xp.sin(theta), xp.cos(theta)
    tt = st / ct
    w1 = phid - st * psid
    w2 = cp * thetad + sp * ct * psid
    w3 = -sp * thetad + cp * ct * psid
    # Psi^-T g: Psi^-1 = [[1, sp tt, cp tt], [0, cp, -sp], [0, sp/ct, cp/ct]]
    g1 = gext[0]
    g2 = sp * tt * gext[0] + cp * gext[1] + sp / ct * gext[2]
    g3 = cp * tt * gext[0] - sp * gext[1] + cp / ct * gext[2]
    tb2 = tau[1] - magl * cp * ct
    tb3 = tau[2] + magl * sp * ct
    wd1 = (tau[0] + g1 - (Jzz - Jyy) * w2 * w3) / Jxx
    wd2 = (tb2 + g2 - (Jxx - Jzz) * w3 * w1) / Jyy
    wd3 = (tb3 + g3 - (Jyy - Jxx) * w1 * w2) / Jzz
    p1 = -ct * thetad * psid
    p2 = -sp * phid * thetad + (cp * ct * phid - sp * st * thetad) * psid
    p3 = -cp * phid * thetad + (-sp * ct * phid - cp * st * thetad) * psid
    v1, v2, v3 = wd1 - p1, wd2 - p2, wd3 - p3
    return (
        phid,
        thetad,
        psid,
        v1 + sp * tt * v2 + cp * tt * v3,
        cp * v2 - sp * v3,
        (sp * v2 + cp * v3) / ct,
    )


def gravity_torque(phi, theta, magl, xp=SCALAR) -> list:
    """Body gravity torque of a point mass at (l, 0, 0): m_a g l [0, -c(phi)c(theta), s(phi)c(theta)]."""
    ct = xp.cos(theta)
    return [0.0 * phi, -magl * xp.cos(phi) * ct, magl * xp.sin(phi) * ct]


# ------------------------------------------------------------------ external torques
def pulse_torque(t, t0, c0, s0, a_roll, a_pitch, a_yaw, width=1.0, xp=SCALAR) -> list:
    """Sum of half-sine pulses A sin(pi (t - t0_j) / width) on [t0_j, t0_j + width)
    (docs/hover.md#manual-pushes).

    ``c0``, ``s0`` are cos and sin of pi t0_j / width (precomputed) so that one sin and one
    cos of t serve every pulse; ``a_*`` are the signed pulse amplitudes per axis (N m).
    """
    w = math.pi / width
    if xp.scalar:
        # one env: t is a float, so the inactive pulses can be skipped (same values as below)
        g1 = g2 = g3 = 0.0
        S = None
        for j in range(len(t0)):
            if t0[j] <= t < t0[j] + width:
                if S is None:
                    S, C = math.sin(w * t), math.cos(w * t)
                h = S * c0[j] - C * s0[j]
                g1, g2, g3 = g1 + a_roll[j] * h, g2 + a_pitch[j] * h, g3 + a_yaw[j] * h
        return [g1, g2, g3]
    S, C = xp.sin(w * t), xp.cos(w * t)
    g1 = g2 = g3 = 0.0 * t
    for j in range(len(t0)):
        on = ((t >= t0[j]) * (t < t0[j] + width)) * (S * c0[j] - C * s0[j])
        g1 = g1 + a_roll[j] * on
        g2 = g2 + a_pitch[j] * on
        g3 = g3 + a_yaw[j] * on
    return [g1, g2, g3]


# ------------------------------------------------------------------------- actuators
def body_torques(V1, V2, V3, V4, l, Kf, Kt, yaw_sign=1.0) -> list:
    """[T, tau_phi, tau_theta, tau_psi] = B V (N, N m), paper eq. 2 reconstructed
    (docs/hover.md#thrust-and-torque-allocation)."""
    lk = l * Kf
    return [Kf * (V1 + V2 + V3 + V4), lk * (V4 - V2), lk * (V3 - V1), yaw_sign * Kt * (V1 - V2 + V3 - V4)]


def allocate(T, tau_phi, tau_theta, tau_psi, l, Kf, Kt, yaw_sign=1.0) -> list:
    """V = B^-1 [T, tau_phi, tau_theta, tau_psi] (V), docs/hover.md#thrust-and-torque-allocation (no
    clipping)."""
    t0 = T / (4.0 * Kf)
    ar = tau_phi / (2.0 * l * Kf)
    ap = tau_theta / (2.0 * l * Kf)
    ay = yaw_sign * tau_psi / (4.0 * Kt)
    return [t0 - ap + ay, t0 - ar - ay, t0 + ap + ay, t0 + ar - ay]


def switched_on(t, t_on):
    """1.0 for t >= t_on (s), else 0.0: an event decided once per step from t_k
    (docs/hover.md#integration-and-event-timing); t_on = inf is never."""
    return (t >= t_on) * 1.0


def motor_voltages(v1, v2, v3, v4, t, vlim, t_off, failed, lag, p1, p2, p3, p4, xp=SCALAR) -> tuple:
    """The applied voltages (V) of the commanded ones v1..v4, decided once at t = t_k (s)
    (docs/hover.md#actuators, docs/hover.md#motor-failure): each clipped to +-``vlim`` (V;
    inf: no clip), motor ``failed`` (0..3 = V1..V4) at 0 V for t >= ``t_off`` (s; inf: never),
    then the first-order lag ``V = p + lag (v - p)`` from the previously applied p1..p4 (V),
    ``lag = 1 - exp(-dt / tau)`` (negative: no lag)."""
    if vlim < math.inf:
        if xp.scalar:  # the float backend's clip (same values as min(max(v, -vlim), vlim), a NaN stays NaN)
            clip, nl = xp.clip, -vlim
            v1, v2, v3, v4 = clip(v1, nl, vlim), clip(v2, nl, vlim), clip(v3, nl, vlim), clip(v4, nl, vlim)
        else:
            lo, hi = xp.maximum, xp.minimum
            v1, v2, v3, v4 = (hi(lo(v1, -vlim), vlim), hi(lo(v2, -vlim), vlim), hi(lo(v3, -vlim), vlim),
                              hi(lo(v4, -vlim), vlim))
    if t_off < math.inf:
        on = 1.0 - switched_on(t, t_off)
        if failed == 0:
            v1 = v1 * on
        elif failed == 1:
            v2 = v2 * on
        elif failed == 2:
            v3 = v3 * on
        else:
            v4 = v4 * on
    if lag >= 0.0:
        v1, v2, v3, v4 = p1 + lag * (v1 - p1), p2 + lag * (v2 - p2), p3 + lag * (v3 - p3), p4 + lag * (v4 - p4)
    return v1, v2, v3, v4


def allocation_matrix(l, Kf, Kt, yaw_sign=1.0) -> list:
    """B of docs/hover.md#thrust-and-torque-allocation as a 4x4 list of rows (for tests and
    documentation)."""
    lk = l * Kf
    ys = yaw_sign * Kt
    return [[Kf, Kf, Kf, Kf], [0.0, -lk, 0.0, lk], [-lk, 0.0, lk, 0.0], [ys, -ys, ys, -ys]]


def torque_authority(l=0.1969, Kf=KF_MANUAL, Kt=KT_MANUAL, vmax=V_RATING) -> tuple[float, float, float]:
    """Each axis' torque at +-vmax with the other axes idle (N m): (2 l Kf, 2 l Kf, 4 Kt) vmax."""
    return (2.0 * l * Kf * vmax, 2.0 * l * Kf * vmax, 4.0 * Kt * vmax)
