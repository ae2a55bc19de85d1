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
    f = lambda t, x, u: cp.rhs(x, 0.0, 0.0, P)  # noqa: E731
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
    f = lambda t, x, u: cp.rhs(x, 0.0, 0.0, P)  # noqa: E731

    def momentum(x):
        th, thd, _, xcd = x
        return P.mc * xcd + P.m * (xcd - P.l * math.cos(th) * thd)

    x = [0.7, 0.3, 0.0, 0.2]
    m0 = momentum(x)
    for _ in range(200):
        x = rk4(f, 0.0, x, [0.0], 0.01, 10)
    assert momentum(x) == pytest.approx(m0, abs=1e-10)


def test_fused_rhs_equals_composed_rhs():
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = rng.normal(size=4).tolist()
        u, t, us, ds = rng.normal() * 10, rng.uniform(0, 10), rng.uniform(0, 2), rng.uniform(0, 2)
        D = us * (cp.delta_f(x[0], x[1]) + cp.delta_g(x[0]) * u) + ds * math.sin(t)
        a = cp.rhs(x, u, D, P)
        b = cp.rhs_perturbed(t, x, u, P, us, ds)
        assert np.allclose(a, b, rtol=1e-13, atol=1e-13)


def test_scalar_and_array_backends_agree():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(4, 16))
    u = rng.normal(size=16)
    arr = cp.rhs_perturbed(0.3, list(X), u, P, 1.0, 1.0, ARRAY)
    for i in range(16):
        sc = cp.rhs_perturbed(0.3, X[:, i].tolist(), float(u[i]), P, 1.0, 1.0, SCALAR)
        assert np.allclose([a[i] for a in arr], sc, rtol=1e-14, atol=1e-14)


def test_rk4_is_fourth_order():
    """Halving the step divides the error on xdot = -x by ~16."""
    f = lambda t, x, u: [-x[0]]  # noqa: E731
    errs = []
    for n in (10, 20):
        x = rk4(f, 0.0, [1.0], [], 1.0, n)
        errs.append(abs(x[0] - math.exp(-1.0)))
    assert 14 < errs[0] / errs[1] < 17
