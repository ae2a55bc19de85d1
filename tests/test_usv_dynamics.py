"""USV dynamics (docs/usv.md#dynamics, docs/usv.md#disturbances-and-uncertainty): the fused
body-frame rhs against the matrix form, the inertial-frame identities the controllers use against
the body-frame model, energy balance, and the disturbance readings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import usv as dyn
from smc_gym.dynamics.integrators import rk4

P0 = dyn.USVParams()
P_COUPLED = dyn.USVParams(m23=12.0, m32=12.0, d23=4.0, d32=4.0)  # symmetric couplings (Fossen)
S = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def R(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def M(p):
    return np.array([[p.m11, 0, 0], [0, p.m22, p.m23], [0, p.m32, p.m33]], dtype=float)


def Dbar(p):
    return np.array([[p.d11, 0, 0], [0, p.d22, p.d23], [0, p.d32, p.d33]], dtype=float)


def C(p, nu):
    u, v, r = nu
    c13 = -p.m22 * v - 0.5 * (p.m23 + p.m32) * r
    c23 = p.m11 * u
    return np.array([[0, 0, c13], [0, 0, c23], [-c13, -c23, 0]], dtype=float)


def samples(n=20, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x = np.concatenate([rng.uniform(-10, 10, 2), rng.uniform(-7, 7, 1), rng.uniform(-3, 3, 3)])
        tau = rng.uniform([-2500, -2500, -1000], [2500, 2500, 1000])
        yield float(rng.uniform(0, 60)), x, tau, float(rng.uniform(0, 2))


def body_accel_matrix(p, t, x, tau, ds, mode):
    nu = x[3:]
    tw = ds * np.array(dyn.tau_w(t))
    dd = ds * np.array(dyn.delta_d(*nu, mode=mode))
    nudot = np.linalg.solve(M(p), tau + tw - C(p, nu) @ nu - Dbar(p) @ nu - dd)
    return nudot, tw, dd


@pytest.mark.parametrize("p", [P0, P_COUPLED], ids=["paper", "coupled"])
@pytest.mark.parametrize("mode", ["vector", "diag-matrix", "off"])
def test_fused_rhs_equals_matrix_form(p, mode):
    code = dyn.deltad_mode_code(mode)
    for t, x, tau, ds in samples():
        f = np.array(dyn.rhs(t, x.tolist(), tau.tolist(), p, ds, code))
        nudot, _, _ = body_accel_matrix(p, t, x, tau, ds, code)
        np.testing.assert_allclose(f[:3], R(x[2]) @ x[3:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(f[3:], nudot, rtol=1e-12, atol=1e-10)


def test_array_backend_matches_scalar():
    xs = [x for _, x, _, _ in samples(5)]
    taus = [tau for _, _, tau, _ in samples(5)]
    xa = [np.array([x[i] for x in xs]) for i in range(6)]
    ua = [np.array([u[i] for u in taus]) for i in range(3)]
    fa = dyn.rhs(1.3, xa, ua, P0, 0.7, 1, ARRAY, SCALAR)
    for k, (x, u) in enumerate(zip(xs, taus)):
        fs = dyn.rhs(1.3, x.tolist(), u.tolist(), P0, 0.7, 1, SCALAR)
        np.testing.assert_allclose([c[k] for c in fa], fs, rtol=1e-14, atol=1e-12)


def test_inertial_frame_identities_against_body_model():
    """docs/usv.md#dynamics: M_eta etaddot + C_eta etadot + D_eta etadot = R (tau + tau_w), D = Dbar
    + DeltaD."""
    for p in (P0, P_COUPLED):
        for t, x, tau, ds in samples(30, seed=1):
            psi, nu = x[2], x[3:]
            Rm = R(psi)
            f = dyn.rhs(t, x.tolist(), tau.tolist(), p, ds, 1)
            etadot = np.array(f[:3])
            etaddot = np.array(dyn.accel(math.cos(psi), math.sin(psi), f[3:], nu))
            # etaddot = R nudot + r R S nu (independent of dyn.accel)
            np.testing.assert_allclose(etaddot, Rm @ np.array(f[3:]) + nu[2] * Rm @ S @ nu, atol=1e-10)
            M_eta = Rm @ M(p) @ Rm.T
            C_eta = Rm @ (C(p, nu) - nu[2] * M(p) @ S) @ Rm.T
            D_eta = Rm @ Dbar(p) @ Rm.T
            tw = ds * np.array(dyn.tau_w(t))
            dd = ds * np.array(dyn.delta_d(*nu, mode=1))
            lhs = M_eta @ etaddot + C_eta @ etadot + D_eta @ etadot
            # the vector reading: Deltad enters as -R Deltad, i.e. rho = R (tau_w - Deltad)
            rhs_ = Rm @ (tau + tw) - Rm @ dd
            assert np.max(np.abs(lhs - rhs_)) <= 1e-10 * max(1.0, np.max(np.abs(rhs_)))
            # lumped form (paper eq. 5): M_eta etaddot + N = taubar + rho
            c, s = math.cos(psi), math.sin(psi)
            N = np.array(dyn.n_eta(p, c, s, nu.tolist()))
            np.testing.assert_allclose(N, C_eta @ etadot + D_eta @ etadot, rtol=1e-12, atol=1e-10)
            np.testing.assert_allclose(
                np.array(dyn.m_eta_mul(p, c, s, etaddot.tolist())) + N, Rm @ tau + Rm @ (tw - dd), atol=1e-9
            )


def test_m_eta_closed_form_and_inverse():
    p = P0
    rng = np.random.default_rng(2)
    for psi in rng.uniform(-7, 7, 10):
        c, s = math.cos(psi), math.sin(psi)
        Rm = R(psi)
        closed = np.array(
            [
                [p.m11 * c * c + p.m22 * s * s, (p.m11 - p.m22) * s * c, -p.m23 * s],
                [(p.m11 - p.m22) * s * c, p.m11 * s * s + p.m22 * c * c, p.m23 * c],
                [-p.m32 * s, p.m32 * c, p.m33],
            ]
        )
        cols = np.array([dyn.m_eta_mul(p, c, s, list(e)) for e in np.eye(3)]).T
        icols = np.array([dyn.m_eta_inv_mul(p, c, s, list(e)) for e in np.eye(3)]).T
        np.testing.assert_allclose(cols, closed, atol=1e-10)
        np.testing.assert_allclose(cols, Rm @ M(p) @ Rm.T, atol=1e-10)
        np.testing.assert_allclose(icols @ cols, np.eye(3), atol=1e-12)
    for p in (P_COUPLED,):
        for psi in (0.3, -2.0):
            c, s = math.cos(psi), math.sin(psi)
            cols = np.array([dyn.m_eta_mul(p, c, s, list(e)) for e in np.eye(3)]).T
            icols = np.array([dyn.m_eta_inv_mul(p, c, s, list(e)) for e in np.eye(3)]).T
            np.testing.assert_allclose(icols @ cols, np.eye(3), atol=1e-12)


def test_minvdot_exact_and_by_differences():
    """d/dt M_eta^-1 = r R (S M^-1 - M^-1 S) R^T = -M_eta^-1 Mdot_eta M_eta^-1."""
    for p in (P0, P_COUPLED):
        Mi = np.linalg.inv(M(p))
        for psi, r in ((0.4, -1.0), (2.5, 0.7), (-5.0, 2.0)):
            c, s = math.cos(psi), math.sin(psi)
            Rm = R(psi)
            got = np.array([dyn.m_eta_inv_dot_mul(p, c, s, r, list(e)) for e in np.eye(3)]).T
            Mdot = r * Rm @ (S @ M(p) - M(p) @ S) @ Rm.T  # d/dt R M R^T with Rdot = r R S
            Meta_inv = Rm @ Mi @ Rm.T
            np.testing.assert_allclose(got, -Meta_inv @ Mdot @ Meta_inv, atol=1e-12)
            h = 1e-6
            fd = (R(psi + r * h) @ Mi @ R(psi + r * h).T - R(psi - r * h) @ Mi @ R(psi - r * h).T) / (2 * h)
            np.testing.assert_allclose(got, fd, atol=1e-9)


def test_n_body_and_jacobian_diagonal_case():
    p = P0
    for _, x, _, _ in samples(10, seed=3):
        u, v, r = x[3:]
        n = dyn.n_body(p, [u, v, r])
        np.testing.assert_allclose(
            n,
            [(p.m11 - p.m22) * v * r + p.d11 * u, (p.m11 - p.m22) * u * r + p.d22 * v, (p.m22 - p.m11) * u * v + p.d33 * r],
            rtol=1e-13, atol=1e-10,
        )
        J = np.array(
            [
                [p.d11, (p.m11 - p.m22) * r, (p.m11 - p.m22) * v],
                [(p.m11 - p.m22) * r, p.d22, (p.m11 - p.m22) * u],
                [(p.m22 - p.m11) * v, (p.m22 - p.m11) * u, p.d33],
            ]
        )
        w = np.array([0.3, -1.1, 0.7])
        np.testing.assert_allclose(dyn.jn_mul(p, [u, v, r], w.tolist()), J @ w, rtol=1e-13, atol=1e-10)


def test_ndot_against_differences_along_the_motion():
    for p in (P0, P_COUPLED):
        for t, x, tau, ds in samples(8, seed=4):
            f = np.array(dyn.rhs(t, x.tolist(), tau.tolist(), p, ds, 1))

            def N_at(h, x=x, f=f, p=p):
                xh = x + h * f  # first-order motion along the true derivative
                c, s = math.cos(xh[2]), math.sin(xh[2])
                return np.array(dyn.n_eta(p, c, s, xh[3:].tolist()))

            h = 1e-5
            fd = (N_at(h) - N_at(-h)) / (2 * h)
            c, s = math.cos(x[2]), math.sin(x[2])
            etaddot = dyn.accel(c, s, f[3:], x[3:])
            got = np.array(dyn.n_eta_dot(p, c, s, x[3:].tolist(), etaddot))
            np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-5)


def test_energy_balance():
    """C is skew: d/dt (nu^T M nu / 2) = nu^T (tau + tau_w - Dbar nu - Deltad) (M symmetric)."""
    for p in (P0, P_COUPLED):
        for t, x, tau, ds in samples(10, seed=5):
            nu = x[3:]
            f = np.array(dyn.rhs(t, x.tolist(), tau.tolist(), p, ds, 1))
            power = nu @ M(p) @ f[3:]
            tw = ds * np.array(dyn.tau_w(t))
            dd = ds * np.array(dyn.delta_d(*nu, mode=1))
            assert abs(power - nu @ (tau + tw - Dbar(p) @ nu - dd)) <= 1e-9 * max(1.0, abs(power))


def test_unforced_motion_decays_and_rk4_converges():
    p = P0
    x = [0.0, 0.0, 0.3, 2.0, -1.0, 0.5]

    def f(t, x, u):
        return dyn.rhs(t, x, u, p, 0.0, 0)

    energy = lambda y: 0.5 * (p.m11 * y[3] ** 2 + p.m22 * y[4] ** 2 + p.m33 * y[5] ** 2)  # noqa: E731
    y10 = rk4(f, 0.0, x, [0.0, 0.0, 0.0], 0.01, 10)
    y100 = rk4(f, 0.0, x, [0.0, 0.0, 0.0], 0.01, 100)
    assert max(abs(a - b) for a, b in zip(y10, y100)) < 1e-12
    ys = x
    for k in range(200):
        ys2 = rk4(f, 0.01 * k, ys, [0.0, 0.0, 0.0], 0.01, 10)
        assert energy(ys2) < energy(ys)
        ys = ys2


def test_disturbance_readings():
    np.testing.assert_allclose(dyn.tau_w(0.0), [100.0, 200.0, 50.0])
    t = 7.0
    np.testing.assert_allclose(
        dyn.tau_w(t),
        [100 + 50 * math.sin(0.14) * math.cos(7.0), 200 + 50 * math.sin(0.21) * math.cos(5.6), 50 * math.cos(0.07)],
    )
    u, v, r = 3.0, 0.0, -1.0  # along the scenario: ~[20, 0, 0.6]
    np.testing.assert_allclose(dyn.delta_d(u, v, r, 1), [20.0, 0.0, 0.6], atol=1e-12)
    np.testing.assert_allclose(dyn.delta_d(u, v, r, 2), [60.0, 0.0, -0.6], atol=1e-12)
    np.testing.assert_allclose(dyn.delta_d(u, v, r, 0), [0.0, 0.0, 0.0])
    assert dyn.DELTAD_MODES == ("vector", "diag-matrix", "off")


def test_make_rhs_equals_rhs_and_shares_tau_w_cache():
    import numpy as np

    from smc_gym.dynamics import usv as dyn

    rng = np.random.default_rng(4)
    p = dyn.USVParams()
    for dmode in (0, 1, 2):
        f = dyn.make_rhs(p, 1.3, dmode)
        for _ in range(20):
            x = rng.normal(size=6).tolist()
            tau = (rng.normal(size=3) * 100).tolist()
            t = float(rng.uniform(0, 30))
            np.testing.assert_allclose(f(t, x, tau), dyn.rhs(t, x, tau, p, 1.3, dmode), rtol=1e-14, atol=1e-12)
            np.testing.assert_allclose(f(t, x, tau), dyn.rhs(t, x, tau, p, 1.3, dmode), rtol=1e-14, atol=1e-12)
        assert len(f.cache) == 20  # one tau_w per distinct time
