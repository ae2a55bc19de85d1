"""Formula tests of the Quanser 3-DOF Hover model and baselines (docs/hover.md#dynamics,
docs/hover.md#controllers, H6 in docs/hover.md#acceptance-tests)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401  (registers the ids)
from smc_gym.backend import ARRAY
from smc_gym.dynamics import hover as hv
from smc_gym.dynamics.integrators import rk4

J = (0.0552, 0.0552, 0.1104)
X_TV = (0.1, -0.05, 0.2, 0.05, 0.1, -0.02)  # docs/hover.md#mass-matrix-entries test state


def close(a, b, rel=1e-6, abs_zero=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    tol = np.where(b == 0.0, abs_zero, rel * np.abs(b))
    assert np.all(np.abs(a - b) <= tol), (a, b)


def test_mass_matrix_test_vector():
    M = hv.mass_matrix(0.1, -0.05, *J)
    close(M, [[0.0552, 0.0, 0.002758850144], [0.0, 0.05575016245, -0.005476420866],
              [0.002758850144, -0.005476420866, 0.1097133268]])


def test_mass_matrix_is_psi_t_j_psi():
    rng = np.random.default_rng(1)
    for _ in range(20):
        phi, th = rng.uniform(-1.2, 1.2, 2)
        Jr = rng.uniform(0.03, 0.2, 3)
        P = np.array(hv.psi_matrix(phi, th))
        np.testing.assert_allclose(hv.mass_matrix(phi, th, *Jr), P.T @ np.diag(Jr) @ P, rtol=0, atol=1e-15)


def test_coriolis_test_vector_and_matrix_form():
    ctd = hv.coriolis_times_rate(X_TV, *J)
    close(ctd, [-5.044700502e-05, 5.264260938e-05, -5.485284957e-04])
    C = np.array(hv.coriolis_matrix(X_TV, *J))
    np.testing.assert_allclose(C @ np.array(X_TV[3:]), ctd, rtol=0, atol=1e-16)


def test_coriolis_matches_finite_difference_of_mass_matrix():
    """Independent check: M(q)qdd + C qd = tau from the Lagrangian T = 1/2 qd^T M(q) qd.

    C qd = Mdot qd - 1/2 d/dq (qd^T M qd), with Mdot and the gradient by central differences.
    """
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        x = np.concatenate([rng.uniform(-0.8, 0.8, 3), rng.uniform(-2, 2, 3)])
        q, qd = x[:3], x[3:]
        Mf = lambda qq: np.array(hv.mass_matrix(qq[0], qq[1], *J))  # noqa: E731
        Mdot = (Mf(q + h * qd) - Mf(q - h * qd)) / (2 * h)
        grad = np.array([(qd @ Mf(q + h * ei) @ qd - qd @ Mf(q - h * ei) @ qd) / (2 * h) for ei in np.eye(3)])
        np.testing.assert_allclose(hv.coriolis_times_rate(tuple(x), *J), Mdot @ qd - 0.5 * grad, rtol=0, atol=1e-8)


def test_body_rate_identity():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = tuple(np.concatenate([rng.uniform(-1.2, 1.2, 3), rng.uniform(-3, 3, 3)]))
        tau, g = rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3)
        Jr = tuple(rng.uniform(0.03, 0.2, 3))
        magl = rng.uniform(0, 0.5)
        a = hv.rhs(x, tau, g, *Jr, magl)
        b = hv.rhs_body_rate(x, tau, g, *Jr, magl)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_rhs_equals_dense_euler_lagrange_solve_both_modes():
    rng = np.random.default_rng(4)
    for printed in (0.0, 1.0):
        for _ in range(50):
            x = tuple(np.concatenate([rng.uniform(-1.0, 1.0, 3), rng.uniform(-3, 3, 3)]))
            tau, g = rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3)
            magl = rng.uniform(0, 0.5)
            M = np.array(hv.mass_matrix(x[0], x[1], *J, printed))
            C = np.array(hv.coriolis_matrix(x, *J))
            P = np.array(hv.psi_matrix(x[0], x[1]))
            Gb = tau + np.array(hv.gravity_torque(x[0], x[1], magl))
            ref = np.linalg.solve(M, P.T @ Gb - C @ np.array(x[3:]) + g)
            np.testing.assert_allclose(hv.rhs(x, tau, g, *J, magl, printed)[3:], ref, rtol=1e-10, atol=1e-12)


def test_rhs_array_backend_matches_scalar():
    rng = np.random.default_rng(5)
    X = rng.uniform(-0.8, 0.8, (6, 16))
    T, G = rng.uniform(-1, 1, (3, 16)), rng.uniform(-0.1, 0.1, (3, 16))
    out = hv.rhs(list(X), list(T), list(G), *J, 0.2, 0.0, ARRAY)
    for i in range(16):
        np.testing.assert_allclose([o[i] for o in out], hv.rhs(tuple(X[:, i]), T[:, i], G[:, i], *J, 0.2), atol=1e-15)


def test_printed_m22_at_zero_roll_is_jzz():
    M = hv.mass_matrix(0.0, 0.3, *J, 1.0)
    assert M[1][1] == pytest.approx(J[2], abs=1e-15)
    assert hv.mass_matrix(0.0, 0.3, *J, 0.0)[1][1] == pytest.approx(J[1], abs=1e-15)
    assert M[1][1] != pytest.approx(J[1])


def test_kinetic_energy_conserved_without_torque():
    """Torque-free rigid body: 1/2 omega^T J omega is conserved (independent of the M, C algebra)."""
    x = [0.2, -0.3, 0.1, 1.0, -0.7, 2.0]
    f = lambda t, x, u: hv.rhs(x, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.05, 0.07, 0.11)  # noqa: E731

    def energy(x):
        P = np.array(hv.psi_matrix(x[0], x[1]))
        w = P @ np.array(x[3:])
        return 0.5 * w @ np.diag([0.05, 0.07, 0.11]) @ w

    e0 = energy(x)
    for _ in range(2000):
        x = rk4(f, 0.0, x, None, 1e-3)
    assert abs(energy(x) - e0) < 1e-9 * e0


@pytest.mark.parametrize("ys", [1.0, -1.0])
def test_allocation_inverts_b(ys):
    l, kf, kt = 0.1969, hv.KF_MANUAL, hv.KT_MANUAL
    B = np.array(hv.allocation_matrix(l, kf, kt, ys))
    Binv = np.column_stack([hv.allocate(*e, l, kf, kt, ys) for e in np.eye(4)])
    np.testing.assert_allclose(B @ Binv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(Binv @ B, np.eye(4), atol=1e-12)
    V = [3.0, -2.0, 5.0, 1.0]
    np.testing.assert_allclose(hv.body_torques(*V, l, kf, kt, ys), B @ V, atol=1e-15)
    # roll/pitch signs of the NED frame: the left motor (V4) rolls right-side-down (+tau_phi)
    assert hv.body_torques(0, 0, 0, 1.0, l, kf, kt, ys)[1] > 0
    assert hv.body_torques(0, 0, 1.0, 0, l, kf, kt, ys)[2] > 0  # front motor: nose up


def test_torque_authority_and_gravity_torque():
    np.testing.assert_allclose(hv.torque_authority(), (1.123, 1.123, 0.346), atol=6e-4)
    close(hv.gravity_torque(0.0, 0.0, 0.115 * 9.81 * 0.1969), [0.0, -0.22213, 0.0], rel=1e-4)


def test_pulse_torque_half_sines():
    t0 = (1.0, 3.0)
    c0 = tuple(math.cos(math.pi * a) for a in t0)
    s0 = tuple(math.sin(math.pi * a) for a in t0)
    g = lambda t: hv.pulse_torque(t, t0, c0, s0, (0.1, 0.0), (0.0, -0.2), (0.0, 0.0))  # noqa: E731
    close(g(1.5), [0.1, 0.0, 0.0], rel=1e-12)
    close(g(3.25), [0.0, -0.2 * math.sin(math.pi * 0.25), 0.0], rel=1e-12)
    close(g(0.99), [0.0, 0.0, 0.0])
    close(g(2.0), [0.0, 0.0, 0.0])


# ------------------------------------------------------------------ controller test vectors
# (docs/hover.md#controllers)
@pytest.mark.parametrize(
    "name, gamma, integ",
    [
        ("hover/mstw", (-0.109575749, -0.04679472173, -0.5531810475), (3.807307877e-04, 8.04738456e-05, 7.934240264e-04)),
        ("hover/stw", (-0.1680395131, -0.07435865433, -0.6175375136), (0.001, 0.001, 0.001)),
    ],
)
def test_controller_test_vector(name, gamma, integ):
    env = gym.make("smc_gym/QuanserHover3DOF-v0")
    pol = agents.make_policy(name, env)
    o = np.zeros(19)
    o[:6] = X_TV
    close(pol.act(o), gamma)
    close(pol.state, integ)


def test_psi_nom_test_vector():
    lam = np.array([1.5, 1.7, 3.5])
    x = np.array(X_TV)
    s = x[3:] + lam * x[:3]
    close(s, [0.2, 0.015, 0.68])
    psi_nom = np.array(hv.rhs(X_TV, (0, 0, 0), (0, 0, 0), *J)[3:]) + lam * x[3:]
    close(psi_nom, [0.0756659937, 0.1695429779, -0.06503990728])


def test_gain_condition_eq14():
    """Eq. 14 as printed: satisfied for sigma1 = 0.8, violated on roll/pitch for sigma1 = 0.5
    (docs/hover.md#open-questions)."""
    k1, k2 = np.array([6.0, 5.0, 7.0]), np.array([4.0, 4.2, 5.0])
    bound = lambda s1: 1.5**2 * (k1**2 + 4) / (s1 * k1**2)  # noqa: E731
    np.testing.assert_allclose(bound(0.8), [3.125, 3.2625, 3.0421], atol=1e-3)
    assert np.all(k2 > bound(0.8))
    assert list(k2 > bound(0.5)) == [False, False, True]


def test_pulse_torque_scalar_fast_path_equals_array_form():
    rng = np.random.default_rng(6)
    t0 = tuple(rng.uniform(0, 5, 7))
    c0 = tuple(math.cos(math.pi * a) for a in t0)
    s0 = tuple(math.sin(math.pi * a) for a in t0)
    amps = [tuple(rng.uniform(-0.2, 0.2, 7)) for _ in range(3)]
    ts = np.concatenate([rng.uniform(-1, 7, 500), np.array(t0), np.array(t0) + 1.0])
    arr = hv.pulse_torque(ts, t0, c0, s0, *amps, 1.0, ARRAY)
    for i, t in enumerate(ts):
        np.testing.assert_allclose(hv.pulse_torque(float(t), t0, c0, s0, *amps), [a[i] for a in arr], rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["hover/mstw", "hover/stw"])
def test_controller_law_array_backend_matches_scalar(name):
    env = gym.make("smc_gym/QuanserHover3DOF-v0")
    pol = agents.make_policy(name, env)
    rng = np.random.default_rng(7)
    O = rng.uniform(-0.3, 0.3, (19, 8))
    S = rng.uniform(-0.1, 0.1, (3, 8))
    u_arr, s_arr = pol.law(list(O), list(S), ARRAY)
    for i in range(8):
        u, s = pol.law(O[:, i].tolist(), S[:, i].tolist(), pol.xp)
        np.testing.assert_allclose([c[i] for c in u_arr], u, rtol=0, atol=1e-14)
        np.testing.assert_allclose([c[i] for c in s_arr], s, rtol=0, atol=1e-15)
