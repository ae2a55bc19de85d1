"""Attitude of a quad tilt-rotor in VTOL mode (docs/qtr.md#axes-states-and-units,
docs/qtr.md#dynamics, docs/qtr.md#disturbances-uncertainty-and-measurement).

State x = [phi, p, theta, q, psi, r] (rad, rad/s); the paper keeps the small-angle kinematics
phidot = p, thetadot = q, psidot = r (no Euler matrix). Input u = [L, M, N] body moments (N m).
Per channel k (paper eq. 1):

    xdot_(2k-1) = x_(2k),    xdot_(2k) = f_k(x) + sum_j g_kj u_j + sigma_dk

Two forms of (f, g), chosen by ``QTRParams.form``:

* ``"rigid_body"`` (default, docs/qtr.md#rigid-body-form): exactly omegadot = J^-1 (tau - omega x J
  omega) with J = [[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]] (a test checks it to 1e-12);
* ``"printed"`` (docs/qtr.md#printed-form): f1, f3 and g33 = Ixz/Gamma as printed in the paper
(typos kept).

Both forms are one set of coefficients over the rate monomials (pq, qr, pr, p^2 - r^2), so
one right-hand side serves them and a batch of envs (:class:`QTRModel`, fields float or (N,)).
The disturbance torque Delta M(t) of docs/qtr.md#disturbance-torque (N m) is fused into :func:`rhs`
because it is evaluated at every RK4 stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from smc_gym.backend import SCALAR

FORMS = ("rigid_body", "printed")


@dataclass(frozen=True)
class QTRParams:
    """Inertia of the QTR (paper section 7.1) and the form of the attitude model."""

    Ixx: float = 4.782  # roll moment of inertia (kg m^2)
    Iyy: float = 3.258  # pitch moment of inertia (kg m^2)
    Izz: float = 2.837  # yaw moment of inertia (kg m^2)
    Ixz: float = 0.032  # product of inertia (kg m^2); J has -Ixz off the diagonal
    m: float = 6.65  # mass (kg), unused by the attitude model
    form: str = "rigid_body"  # "rigid_body" (docs/qtr.md#rigid-body-form) or "printed" (docs/qtr.md#printed-form)

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"QTRParams: form must be one of {list(FORMS)}, got {self.form!r}")

    @property
    def Gamma(self) -> float:
        """Gamma = Ixx Izz - Ixz^2 (kg^2 m^4)."""
        return self.Ixx * self.Izz - self.Ixz * self.Ixz

    def scaled(self, s) -> QTRParams:
        """Inertias multiplied by s (a float, or a tuple of 4 factors for Ixx, Iyy, Izz, Ixz)."""
        if isinstance(s, (int, float)):
            s = (float(s),) * 4
        return QTRParams(self.Ixx * s[0], self.Iyy * s[1], self.Izz * s[2], self.Ixz * s[3], self.m, self.form)

    @cached_property
    def model(self) -> QTRModel:
        """The coefficients of f and g (computed once per parameter set)."""
        return model_of(self.Ixx, self.Iyy, self.Izz, self.Ixz, self.form)


@dataclass(frozen=True)
class QTRModel:
    """f_k = sum of coefficients times rate monomials; g the 3x3 input gain (1/(kg m^2)).

    f1 = a_pq pq + a_qr qr + a_pr pr,  f2 = b_pr pr + b_pp (p^2 - r^2),
    f3 = c_pq pq + c_qr qr + c_pr pr   (rad/s^2, rates in rad/s; the f coefficients are inertia ratios, dimensionless)
    g  = [[g11, 0, g13], [0, g22, 0], [g31, 0, g33]].
    """

    a_pq: float
    a_qr: float
    a_pr: float
    b_pr: float
    b_pp: float
    c_pq: float
    c_qr: float
    c_pr: float
    g11: float
    g13: float
    g22: float
    g31: float
    g33: float

    @property
    def ginv(self) -> tuple[float, float, float, float, float]:
        """(h11, h13, h22, h31, h33): the inverse of g (block 2x2 roll/yaw, scalar pitch)."""
        det = self.g11 * self.g33 - self.g13 * self.g31
        return self.g33 / det, -self.g13 / det, 1.0 / self.g22, -self.g31 / det, self.g11 / det


def model_of(Ixx, Iyy, Izz, Ixz, form: str = "rigid_body") -> QTRModel:
    """Coefficients of (f, g) for the given inertias (floats or (N,) arrays)."""
    G = Ixx * Izz - Ixz * Ixz
    s = Ixx - Iyy + Izz
    z = Ixx * 0.0
    if form == "rigid_body":  # docs/qtr.md#rigid-body-form (Stevens & Lewis / Beard & McLain Gamma_1..8)
        return QTRModel(
            a_pq=Ixz * s / G, a_qr=-(Izz * (Izz - Iyy) + Ixz * Ixz) / G, a_pr=z,
            b_pr=(Izz - Ixx) / Iyy, b_pp=-Ixz / Iyy,
            c_pq=((Ixx - Iyy) * Ixx + Ixz * Ixz) / G, c_qr=-Ixz * s / G, c_pr=z,
            g11=Izz / G, g13=Ixz / G, g22=1.0 / Iyy, g31=Ixz / G, g33=Ixx / G,
        )
    if form == "printed":  # docs/qtr.md#printed-form, the paper's eq. 1 coefficients as printed (typos kept)
        return QTRModel(
            a_pq=z, a_qr=Ixz * s / G, a_pr=(Izz * (Iyy - Ixx) - Ixz * Ixz) / G,
            b_pr=(Izz - Ixx) / Iyy, b_pp=-Ixz / Iyy,  # printed Ixz (x6^2 - x2^2)
            c_pq=z, c_qr=Ixx * (Ixx - Iyy) / G, c_pr=Ixz * s / G,
            g11=Izz / G, g13=Ixz / G, g22=1.0 / Iyy, g31=Ixz / G, g33=Ixz / G,  # printed g33 = Ixz/Gamma
        )
    raise ValueError(f"form must be one of {list(FORMS)}, got {form!r}")


def f_terms(p, q, r, m: QTRModel) -> tuple:
    """Drift f(omega) (rad/s^2) of the model m at rates p, q, r (rad/s)."""
    return (
        m.a_pq * p * q + m.a_qr * q * r + m.a_pr * p * r,
        m.b_pr * p * r + m.b_pp * (p * p - r * r),
        m.c_pq * p * q + m.c_qr * q * r + m.c_pr * p * r,
    )


def g_times(u1, u2, u3, m: QTRModel) -> tuple:
    """g u (rad/s^2) for the moments u (N m)."""
    return m.g11 * u1 + m.g13 * u3, m.g22 * u2, m.g31 * u1 + m.g33 * u3


def delta_m(t, xp=SCALAR) -> tuple:
    """The paper's time-varying disturbance Delta M(t) (docs/qtr.md#disturbance-torque), rows roll,
    pitch, yaw (N m)."""
    return (
        3.0 * xp.sin(0.9 * t) + 6.0 * xp.cos(0.2 * t),
        2.0 * xp.sin(0.3 * t) + 7.0 * xp.cos(0.6 * t),
        6.0 * xp.sin(0.7 * t) + 2.0 * xp.cos(0.5 * t),
    )


def rhs(t, x, u, m: QTRModel, ds, da, xp=SCALAR) -> tuple:
    """State derivative under moments u (N m) and the disturbance of docs/qtr.md#disturbance-torque.

    ``ds`` scales Delta M(t) entering as a torque (N m, "torque" entry), ``da`` scales it
    entering directly as an angular acceleration (rad/s^2, "acceleration" entry); one of them
    is 0 in the env. With ds = da = 0 this is the undisturbed plant. Fused (no helper calls):
    it runs four times per 1 ms control step.
    """
    _, p, _, q, _, r = x
    d1 = 3.0 * xp.sin(0.9 * t) + 6.0 * xp.cos(0.2 * t)
    d2 = 2.0 * xp.sin(0.3 * t) + 7.0 * xp.cos(0.6 * t)
    d3 = 6.0 * xp.sin(0.7 * t) + 2.0 * xp.cos(0.5 * t)
    L = u[0] + ds * d1
    M = u[1] + ds * d2
    N = u[2] + ds * d3
    pq, qr, pr = p * q, q * r, p * r
    return (
        p,
        m.a_pq * pq + m.a_qr * qr + m.a_pr * pr + m.g11 * L + m.g13 * N + da * d1,
        q,
        m.b_pr * pr + m.b_pp * (p * p - r * r) + m.g22 * M + da * d2,
        r,
        m.c_pq * pq + m.c_qr * qr + m.c_pr * pr + m.g31 * L + m.g33 * N + da * d3,
    )


class QTRRHS:
    """:func:`rhs` with the model and the disturbance scales bound: ``QTRRHS(m, ds, da, xp).f(t, x, u)``.

    An object, not a closure, so that an env holding ``f`` pickles and deep-copies.
    """

    __slots__ = ("m", "ds", "da", "xp")

    def __init__(self, m: QTRModel, ds, da, xp=SCALAR) -> None:
        self.m, self.ds, self.da, self.xp = m, ds, da, xp

    def f(self, t, x, u):
        return rhs(t, x, u, self.m, self.ds, self.da, self.xp)


def composite_disturbance(t, x, u, true: QTRModel, nom: QTRModel, ds, da, xp=SCALAR) -> tuple:
    """(sigma_true (3, rad/s^2), tau_d (3)): the composite disturbance of
    docs/qtr.md#disturbance-torque at (t, x, u).

    sigma = f_true - f_nom + (g_true - g_nom) u + g_true tau_d,  tau_d = ds Delta M(t) (N m)
    for the "torque" entry; for the "acceleration" entry sigma gets + da Delta M(t) (rad/s^2)
    instead. The second triple is ds Delta M + da Delta M (the applied disturbance, in the
    unit of its entry). Equals rhs(true) - rhs(nominal, no disturbance) on the rate rows.
    """
    _, p, _, q, _, r = x
    d1, d2, d3 = delta_m(t, xp)
    pq, qr, pr, pp = p * q, q * r, p * r, p * p - r * r
    L, M, N = u[0] + ds * d1, u[1] + ds * d2, u[2] + ds * d3
    s1 = (true.a_pq - nom.a_pq) * pq + (true.a_qr - nom.a_qr) * qr + (true.a_pr - nom.a_pr) * pr
    s1 = s1 + true.g11 * L + true.g13 * N - nom.g11 * u[0] - nom.g13 * u[2] + da * d1
    s2 = (true.b_pr - nom.b_pr) * pr + (true.b_pp - nom.b_pp) * pp + true.g22 * M - nom.g22 * u[1] + da * d2
    s3 = (true.c_pq - nom.c_pq) * pq + (true.c_qr - nom.c_qr) * qr + (true.c_pr - nom.c_pr) * pr
    s3 = s3 + true.g31 * L + true.g33 * N - nom.g31 * u[0] - nom.g33 * u[2] + da * d3
    k = ds + da
    return (s1, s2, s3, k * d1, k * d2, k * d3)
