"""Inverted pendulum on a cart (docs/cartpole.md#states-input-and-observation,
docs/cartpole.md#dynamics).

theta is measured from the upright vertical, positive when the pole top leans left; the
pole's centre of mass sits at (x_c - l sin theta, l cos theta). u is the horizontal force on
the cart (N), positive right. With S(theta) = l (4/3 - m cos^2(theta) / (mc + m)):

    thetaddot = f0(x) + g0(x) u + D(t, x, u)                               (paper eq. 1, 3)
    xcddot    = (u - m l thetadot^2 sin theta + m l thetaddot cos theta) / (mc + m)

D is an angular-acceleration perturbation acting as a pure couple on the pole, so the cart
force balance uses the actual thetaddot (docs/cartpole.md#dynamics). With D = 0 this is exactly the
Lagrangian cart-pole (tests check it against the energy of the frictionless system).
"""

from __future__ import annotations

from dataclasses import dataclass

from smc_gym.backend import SCALAR


@dataclass(frozen=True)
class CartPoleParams:
    """Nominal parameters of the paper (docs/cartpole.md#dynamics)."""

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
    """Chosen drift uncertainty 0.5 (sin theta + cos thetadot), |.| <= 1
    (docs/cartpole.md#model-uncertainty) [C]."""
    return 0.5 * (xp.sin(theta) + xp.cos(thetadot))


def delta_g(theta, xp=SCALAR):
    """Chosen input-gain uncertainty 0.2 cos theta (docs/cartpole.md#model-uncertainty) [C]."""
    return 0.2 * xp.cos(theta)


def disturbance_terms(t, theta, thetadot, u, us, ds, xp=SCALAR) -> list:
    """[D, us Delta_f, us Delta_g u, d] (rad/s^2) at (t, x, u): the perturbation of :class:`CartPoleRHS`
    term by term, for ``info["disturbance"]`` (with ``us``, ``ds`` the env's scales; d = ds sin t).

    D here is the sum of the three reported terms; the plant sums the same terms as
    ``us (Delta_f + Delta_g u) + d``, which can differ from this D in the last bit.
    """
    dfv = us * delta_f(theta, thetadot, xp)
    dgu = us * delta_g(theta, xp) * u
    d = ds * xp.sin(t)
    return [dfv + dgu + d, dfv, dgu, d]


class CartPoleRHS:
    """The plant's right-hand side with the paper's perturbation, parameters bound once: the one
    copy of the equations of motion (module docstring) that the envs integrate.

    ``CartPoleRHS(p, us, ds, xp).f(t, x, u) -> (thetadot, thetaddot, x_cdot, x_cddot)`` with
    D = us (Delta_f + Delta_g u_0) + ds sin t (docs/cartpole.md#disturbances-and-uncertainty;
    ``us``, ``ds`` floats or (N,) arrays). An object, not a closure, so that an env holding ``f``
    pickles and deep-copies.
    """

    __slots__ = ("c",)

    def __init__(self, p: CartPoleParams, us, ds, xp=SCALAR) -> None:
        mt = p.mc + p.m
        ml = p.m * p.l
        m_mt = p.m / mt
        # (sin, cos, g, m l / mt, 1 / mt, 4/3 l, l m / mt, m l, us, ds)
        self.c = (xp.sin, xp.cos, p.g, ml / mt, 1.0 / mt, 4.0 / 3.0 * p.l, p.l * m_mt, ml, us, ds)

    def f(self, t, x, u):
        """The state derivative at time t (s), state x, force u = [u_0] (N). It runs 40 times per
        control step, so S(theta), f0, g0 and the perturbation are fused here (Delta_f, Delta_g as
        in :func:`delta_f`, :func:`delta_g`; the test suite checks it against their composition)."""
        sin, cos, g, ml_mt, inv_mt, l43, lm_mt, ml, us, ds = self.c
        th, thd, _, xcd = x
        u0 = u[0]
        s = sin(th)
        c = cos(th)
        thd2 = thd * thd
        thdd = (g * s - ml_mt * thd2 * c * s + inv_mt * c * u0) / (l43 - lm_mt * c * c) + (
            us * (0.5 * (s + cos(thd)) + 0.2 * c * u0) + ds * sin(t)
        )
        return thd, thdd, xcd, (u0 - ml * thd2 * s + ml * thdd * c) * inv_mt


def make_rhs(p: CartPoleParams, us, ds, xp=SCALAR):
    """``f(t, x, u)`` of :class:`CartPoleRHS` (a picklable bound method)."""
    return CartPoleRHS(p, us, ds, xp).f


def rhs(t, x, u, p: CartPoleParams, us=0.0, ds=0.0, xp=SCALAR) -> tuple:
    """One evaluation of :class:`CartPoleRHS` at force u (a float, N): the derivative of
    x = [theta, thetadot, x_c, x_cdot]; ``us = ds = 0`` is the unperturbed plant."""
    return CartPoleRHS(p, us, ds, xp).f(t, x, (u,))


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
