"""QTR attitude model: rigid-body identity, the test vectors of docs/qtr.md#nominal-parameters,
printed form, Delta M."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_gym.backend import ARRAY
from smc_gym.dynamics import qtr as qd

NOM = qd.QTRParams()


def _J(P: qd.QTRParams) -> np.ndarray:
    return np.array([[P.Ixx, 0.0, -P.Ixz], [0.0, P.Iyy, 0.0], [-P.Ixz, 0.0, P.Izz]])


def _omegadot_rhs(P, w, tau):
    x = (0.0, w[0], 0.0, w[1], 0.0, w[2])
    d = qd.rhs(0.0, x, tuple(tau), P.model, 0.0, 0.0)
    return np.array([d[1], d[3], d[5]])


@pytest.mark.parametrize("scale", [1.0, 1.12, 0.88])
def test_rigid_body_identity(scale):
    """f + g tau equals J^-1 (tau - omega x J omega) to 1e-12 for random omega, tau."""
    P = NOM.scaled(scale)
    J = _J(P)
    rng = np.random.default_rng(1)
    for _ in range(200):
        w = rng.normal(scale=2.0, size=3)
        tau = rng.normal(scale=20.0, size=3)
        ref = np.linalg.solve(J, tau - np.cross(w, J @ w))
        got = _omegadot_rhs(P, w, tau)
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * (1 + np.abs(ref).max()))


def test_kinematics_rows_are_rates():
    d = qd.rhs(0.3, (0.1, 0.2, -0.3, 0.4, 0.5, -0.6), (1.0, 2.0, 3.0), NOM.model, 1.0, 0.0)
    assert (d[0], d[2], d[4]) == (0.2, 0.4, -0.6)


def test_vectors_3_3():
    m = NOM.model
    assert NOM.Gamma == pytest.approx(13.56551, rel=1e-9)
    f = qd.f_terms(0.1, -0.2, 0.3, m)
    assert f == pytest.approx((-0.005483923568, -0.01712400246, -0.01012882818), rel=1e-8)
    assert m.g11 == pytest.approx(0.2091333094, rel=1e-8)
    assert m.g13 == m.g31 == pytest.approx(0.002358923476, rel=1e-8)
    assert m.g22 == pytest.approx(0.3069367710, rel=1e-8)
    assert m.g33 == pytest.approx(0.3525116269, rel=1e-8)
    gu = qd.g_times(1.0, 2.0, -1.0, m)
    assert gu == pytest.approx((0.2067743859, 0.6138735421, -0.3501527034), rel=1e-8)


def test_printed_form_as_printed():
    """docs/qtr.md#printed-form: printed f1, f2, f3, g33 = Ixz/Gamma; f2 equals the rigid-body
    f2."""
    P = qd.QTRParams(form="printed")
    Ixx, Iyy, Izz, Ixz, G = P.Ixx, P.Iyy, P.Izz, P.Ixz, P.Gamma
    x2, x4, x6 = 0.1, -0.2, 0.3
    f = qd.f_terms(x2, x4, x6, P.model)
    f1 = (Ixz * (Ixx - Iyy + Izz) * x4 * x6 + (Izz * (Iyy - Ixx) - Ixz**2) * x2 * x6) / G
    f2 = ((Izz - Ixx) * x2 * x6 + Ixz * (x6**2 - x2**2)) / Iyy
    f3 = (Ixx * (Ixx - Iyy) * x4 * x6 + Ixz * (Ixx - Iyy + Izz) * x2 * x6) / G
    assert f == pytest.approx((f1, f2, f3), rel=1e-12)
    assert f[1] == pytest.approx(qd.f_terms(x2, x4, x6, NOM.model)[1], rel=1e-12)
    m = P.model
    assert (m.g11, m.g13, m.g22, m.g31, m.g33) == pytest.approx((Izz / G, Ixz / G, 1 / Iyy, Ixz / G, Ixz / G))
    # docs/qtr.md#printed-form, docs/qtr.md#actuator: printed yaw gain of g^-1 is Gamma Izz / (Ixz
    # (Izz - Ixz)) ~ 429 kg m^2
    assert m.ginv[4] == pytest.approx(G * Izz / (Ixz * (Izz - Ixz)), rel=1e-12)
    assert 428 < m.ginv[4] < 430
    assert np.linalg.cond([[m.g11, 0, m.g13], [0, m.g22, 0], [m.g31, 0, m.g33]]) == pytest.approx(132, rel=0.01)


def test_ginv_is_inverse():
    for form in qd.FORMS:
        m = qd.QTRParams(form=form).model
        G = np.array([[m.g11, 0, m.g13], [0, m.g22, 0], [m.g31, 0, m.g33]])
        h11, h13, h22, h31, h33 = m.ginv
        H = np.array([[h11, 0, h13], [0, h22, 0], [h31, 0, h33]])
        assert np.allclose(H @ G, np.eye(3), atol=1e-12)


def test_delta_m_and_entries():
    t = 1.7
    d = qd.delta_m(t)
    assert d == pytest.approx((3 * math.sin(0.9 * t) + 6 * math.cos(0.2 * t),
                               2 * math.sin(0.3 * t) + 7 * math.cos(0.6 * t),
                               6 * math.sin(0.7 * t) + 2 * math.cos(0.5 * t)))
    assert qd.delta_m(0.0) == (6.0, 7.0, 2.0)
    x = (0.0, 0.1, 0.0, -0.2, 0.0, 0.3)
    u = (1.0, 2.0, -1.0)
    m = NOM.model
    # torque entry = rhs with u + Delta M; acceleration entry adds Delta M to the rate rows
    a = qd.rhs(t, x, u, m, 1.0, 0.0)
    b = qd.rhs(t, x, tuple(ui + di for ui, di in zip(u, d, strict=True)), m, 0.0, 0.0)
    assert a == pytest.approx(b, rel=1e-14)
    c = qd.rhs(t, x, u, m, 0.0, 1.0)
    z = qd.rhs(t, x, u, m, 0.0, 0.0)
    assert (c[1] - z[1], c[3] - z[3], c[5] - z[5]) == pytest.approx(d, rel=1e-12)


@pytest.mark.parametrize("ds,da", [(1.0, 0.0), (0.0, 1.0), (math.pi / 180, 0.0)])
def test_composite_disturbance_is_true_minus_nominal(ds, da):
    true = NOM.scaled((1.12, 0.9, 1.05, 1.1)).model
    nom = NOM.model
    x, u, t = (0.01, 0.4, -0.02, -0.3, 0.03, 0.2), (3.0, -2.0, 5.0), 2.3
    s = qd.composite_disturbance(t, x, u, true, nom, ds, da)
    ft, fn = qd.rhs(t, x, u, true, ds, da), qd.rhs(t, x, u, nom, 0.0, 0.0)
    assert s[:3] == pytest.approx((ft[1] - fn[1], ft[3] - fn[3], ft[5] - fn[5]), rel=1e-12, abs=1e-15)
    assert s[3:] == pytest.approx(tuple((ds + da) * v for v in qd.delta_m(t)), rel=1e-14)


def test_rhs_batches():
    """The same rhs over (N,) arrays equals N scalar calls (vector-env readiness)."""
    rng = np.random.default_rng(2)
    X = rng.normal(size=(6, 5))
    U = rng.normal(size=(3, 5))
    t = np.linspace(0, 3, 5)
    s = rng.uniform(0.88, 1.12, size=(4, 5))
    m = qd.model_of(NOM.Ixx * s[0], NOM.Iyy * s[1], NOM.Izz * s[2], NOM.Ixz * s[3])
    out = qd.rhs(t, list(X), list(U), m, 1.0, 0.0, ARRAY)
    for i in range(5):
        mi = qd.model_of(NOM.Ixx * s[0, i], NOM.Iyy * s[1, i], NOM.Izz * s[2, i], NOM.Ixz * s[3, i])
        ref = qd.rhs(float(t[i]), tuple(X[:, i]), tuple(U[:, i]), mi, 1.0, 0.0)
        assert np.allclose([o[i] for o in out], ref, rtol=1e-13, atol=1e-15)
