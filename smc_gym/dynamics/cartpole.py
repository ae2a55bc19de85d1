"""Inverted pendulum on a cart (seed 004, spec cartpole.md sections 2-3).

theta is measured from the upright vertical, positive when the pole top leans left; the
pole's centre of mass sits at (x_c - l sin theta, l cos theta). u is the horizontal force on
the cart (N), positive right. With S(theta) = l (4/3 - m cos^2(theta) / (mc + m)):

    thetaddot = f0(x) + g0(x) u + D(t, x, u)                               (paper eq. 1, 3)
    xcddot    = (u - m l thetadot^2 sin theta + m l thetaddot cos theta) / (mc + m)

D is an angular-acceleration perturbation acting as a pure couple on the pole, so the cart
force balance uses the actual thetaddot (spec section 3). With D = 0 this is exactly the
Lagrangian cart-pole (tests check it against the energy of the frictionless system).
"""

from __future__ import annotations

from dataclasses import dataclass

from smc_gym.backend import SCALAR


@dataclass(frozen=True)
class CartPoleParams:
    """Nominal parameters of the paper (spec section 3)."""

    mc: float = 1.0  # cart mass (kg)
    m: float = 0.1  # pole mass (kg)
    l: float = 0.5  # half pole length: pivot to pole centre of mass (m)
    g: float = 9.81  # gravitational acceleration (m/s^2)

    @property
    def total_mass(self) -> float:  # (kg)
        return self.mc + self.m


def S(theta, p: CartPoleParams, xp=SCALAR):
    """S(theta) = l (4/3 - m cos^2 theta / (mc + m))  (m)."""
    c = xp.cos(theta)
    return p.l * (4.0 / 3.0 - p.m * c * c / (p.mc + p.m))


def f0(theta, thetadot, p: CartPoleParams, xp=SCALAR):
    """Nominal drift (rad/s^2), paper eq. 3."""
    s, c = xp.sin(theta), xp.cos(theta)
    mt = p.mc + p.m
    return (p.g * s - p.m * p.l * thetadot * thetadot * c * s / mt) / (p.l * (4.0 / 3.0 - p.m * c * c / mt))


def g0(theta, p: CartPoleParams, xp=SCALAR):
    """Nominal input gain (1/kg per m, i.e. rad/s^2 per N), paper eq. 3."""
    c = xp.cos(theta)
    mt = p.mc + p.m
    return (c / mt) / (p.l * (4.0 / 3.0 - p.m * c * c / mt))


def delta_f(theta, thetadot, xp=SCALAR):
    """Chosen drift uncertainty 0.5 (sin theta + cos thetadot), |.| <= 1 (spec section 4) [C]."""
    return 0.5 * (xp.sin(theta) + xp.cos(thetadot))


def delta_g(theta, xp=SCALAR):
    """Chosen input-gain uncertainty 0.2 cos theta (spec section 4) [C]."""
    return 0.2 * xp.cos(theta)


def rhs(x, u, D, p: CartPoleParams, xp=SCALAR) -> list:
    """State derivative of x = [theta, thetadot, x_c, x_cdot] under force u and perturbation D.

    ``D`` is the total angular-acceleration perturbation Delta_f + Delta_g u + d (rad/s^2).
    """
    th, thd, _, xcd = x
    s, c = xp.sin(th), xp.cos(th)
    mt = p.mc + p.m
    ml = p.m * p.l
    den = p.l * (4.0 / 3.0 - p.m * c * c / mt)
    thdd = (p.g * s - ml * thd * thd * c * s / mt + (c / mt) * u) / den + D
    xcdd = (u - ml * thd * thd * s + ml * thdd * c) / mt
    return [thd, thdd, xcd, xcdd]


def make_rhs(p: CartPoleParams, us, ds, xp=SCALAR):
    """The plant's right-hand side with the paper's perturbation, parameters bound once.

    Returns ``f(t, x, u) -> (thetadot, thetaddot, x_cdot, x_cddot)`` with
    D = us (Delta_f + Delta_g u_0) + ds sin t (spec section 4). Constants are bound as locals
    because f runs 40 times per control step; ``us``, ``ds`` may be floats or (N,) arrays.
    It equals ``rhs(x, u_0, D, p)`` (a test checks it).
    """
    sin, cos = xp.sin, xp.cos
    g, m, l = p.g, p.m, p.l
    mt = p.mc + p.m
    ml = m * l
    ml_mt = ml / mt
    m_mt = m / mt
    inv_mt = 1.0 / mt
    l43 = 4.0 / 3.0 * l
    lm_mt = l * m_mt

    def f(t, x, u):
        th, thd, _, xcd = x
        u0 = u[0]
        s = sin(th)
        c = cos(th)
        thd2 = thd * thd
        thdd = (g * s - ml_mt * thd2 * c * s + inv_mt * c * u0) / (l43 - lm_mt * c * c) + (
            us * (0.5 * (s + cos(thd)) + 0.2 * c * u0) + ds * sin(t)
        )
        return thd, thdd, xcd, (u0 - ml * thd2 * s + ml * thdd * c) * inv_mt

    return f


def rhs_perturbed(t, x, u, p: CartPoleParams, us, ds, xp=SCALAR) -> tuple:
    """One evaluation of :func:`make_rhs` (for tests and one-off use)."""
    return make_rhs(p, us, ds, xp)(t, x, [u])


def energy(x, p: CartPoleParams) -> float:
    """Total mechanical energy (J) of the frictionless cart-pole (uniform rod of length 2l)."""
    import math

    th, thd, _, xcd = x
    # pole centre of mass velocity: (xcd - l cos(th) thd, -l sin(th) thd)
    vx = xcd - p.l * math.cos(th) * thd
    vy = -p.l * math.sin(th) * thd
    kin = 0.5 * p.mc * xcd**2 + 0.5 * p.m * (vx**2 + vy**2) + 0.5 * (p.m * p.l**2 / 3.0) * thd**2
    pot = p.m * p.g * p.l * math.cos(th)
    return kin + pot
