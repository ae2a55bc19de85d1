"""Cart-pole dynamics checked against an independent derivation (energy of the Lagrangian system)."""

import math

import numpy as np
import pytest

from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import cartpole as cp
from smc_gym.dynamics.integrators import rk4

P = cp.CartPoleParams()


def test_nominal_values_of_spec():
    assert cp.S(0.0, P) == pytest.approx(0.62121, abs=1e-5)
    assert cp.g0(0.0, P) == pytest.approx(1.46341, abs=1e-5)
    # f0 ~ 15.79 sin(theta) near upright
    assert cp.f0(1e-4, 0.0, P) / math.sin(1e-4) == pytest.approx(15.79, abs=0.01)


def test_energy_conserved_frictionless_unforced():
    """RK4 at 1 ms keeps the energy of the free cart-pole to 1e-9 relative over 5 s of large swings."""
    f = cp.make_rhs(P, 0.0, 0.0)  # the unperturbed plant
    x = [1.2, 0.0, 0.0, 0.0]
    e0 = cp.energy(x, P)
    drift = 0.0
    for _ in range(500):
        x = rk4(f, 0.0, x, [0.0], 0.01, 10)
        drift = max(drift, abs(cp.energy(x, P) - e0) / abs(e0))
    assert drift < 1e-9
    assert max(abs(v) for v in x) > 0.1  # it did move


def test_momentum_conserved_unforced():
    """No horizontal external force: total horizontal momentum is conserved."""
    f = cp.make_rhs(P, 0.0, 0.0)  # the unperturbed plant

    def momentum(x):
        th, thd, _, xcd = x
        return P.mc * xcd + P.m * (xcd - P.l * math.cos(th) * thd)

    x = [0.7, 0.3, 0.0, 0.2]
    m0 = momentum(x)
    for _ in range(200):
        x = rk4(f, 0.0, x, [0.0], 0.01, 10)
    assert momentum(x) == pytest.approx(m0, abs=1e-10)


def test_fused_rhs_equals_composed_rhs():
    """The fused plant equals f0 + g0 u + D (the controllers' nominal functions and the paper's
    perturbation, composed) with the cart equation of the module docstring."""
    rng = np.random.default_rng(1)
    mt, ml = P.mc + P.m, P.m * P.l
    for _ in range(50):
        x = rng.normal(size=4).tolist()
        u, t, us, ds = rng.normal() * 10, rng.uniform(0, 10), rng.uniform(0, 2), rng.uniform(0, 2)
        th, thd = x[0], x[1]
        D = us * (cp.delta_f(th, thd) + cp.delta_g(th) * u) + ds * math.sin(t)
        thdd = cp.f0(th, thd, P) + cp.g0(th, P) * u + D
        xcdd = (u - ml * thd * thd * math.sin(th) + ml * thdd * math.cos(th)) / mt
        b = cp.rhs(t, x, u, P, us, ds)
        assert np.allclose([thd, thdd, x[3], xcdd], b, rtol=1e-13, atol=1e-13)
        # info["disturbance"] terms: the same Delta_f, Delta_g u, d
        tot, dfv, dgu, d = cp.disturbance_terms(t, th, thd, u, us, ds)
        assert (dfv, dgu, d) == (us * cp.delta_f(th, thd), us * cp.delta_g(th) * u, ds * math.sin(t))
        assert tot == pytest.approx(D, rel=1e-14, abs=1e-14)


def test_scalar_and_array_backends_agree():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(4, 16))
    u = rng.normal(size=16)
    arr = cp.rhs(0.3, list(X), u, P, 1.0, 1.0, ARRAY)
    for i in range(16):
        sc = cp.rhs(0.3, X[:, i].tolist(), float(u[i]), P, 1.0, 1.0, SCALAR)
        assert np.allclose([a[i] for a in arr], sc, rtol=1e-14, atol=1e-14)


def test_rk4_is_fourth_order():
    """Halving the step divides the error on xdot = -x by ~16."""
    f = lambda t, x, u: [-x[0]]  # noqa: E731
    errs = []
    for n in (10, 20):
        x = rk4(f, 0.0, [1.0], [], 1.0, n)
        errs.append(abs(x[0] - math.exp(-1.0)))
    assert 14 < errs[0] / errs[1] < 17
