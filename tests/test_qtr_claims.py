"""Paper claims of seed 000 as acceptance tests T1-T6 (docs/qtr.md#claims-and-tests).

Each (scenario, scheme) pair is simulated once (20 s = 20 000 steps, ~2 s) and shared. Logs
follow docs/qtr.md#claims-and-tests: per step k, the true state at t_k, u_k as applied, sigma_hat
after the ESO update of step k, s_k, and sigma_true at (t_k, x(t_k), u_k). Seed 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import load_script

import smc_gym  # noqa: F401
from agents.qtr import ESOGains, FNTSMESOGains, LFNTSMESOGains, fntsm_terms, lfntsm_terms

S1, S2 = "qtr/lfntsm_eso", "qtr/fntsm_eso"
XD_DEG = np.array([3.0, 5.0, 2.0])


def simulate(scenario: str, scheme: str, seed: int = 0, env_kw=None, pol_kw=None) -> dict:
    g = load_script("qtr_report").log_episode(scenario, scheme, seed, env_kw, pol_kw)  # the docs/qtr.md#claims-and-tests log
    X, U, SH, ST, S, t, term = (g[k] for k in ("X", "U", "SH", "ST", "S", "t", "terminated"))
    ang = np.degrees(X[:, [0, 2, 4]])
    err = ang - XD_DEG
    late, w2, w05 = t >= 10.0, t >= 2.0, t >= 0.5
    hit = ang >= 0.9 * XD_DEG
    return {
        "n": len(X),
        "terminated": bool(term),
        "finite": bool(np.isfinite(X).all() and np.isfinite(U).all()),
        "overshoot": np.maximum(0.0, ang.max(0) / XD_DEG - 1.0) * 100.0,
        "t90": np.array([t[np.argmax(hit[:, c])] if hit[:, c].any() else np.inf for c in range(3)]),
        "err_late": np.abs(err[late]).max(0),
        "ise": (err**2).sum(0) * g["dt"],
        "eso_ratio": np.sqrt(((SH - ST)[w2] ** 2).mean(0)) / np.sqrt((ST[w2] ** 2).mean(0)),
        "sigma_peak_ratio": np.abs(SH[w05]).max(0) / np.abs(ST[w05]).max(0),
        "tv": np.abs(np.diff(U, axis=0)).sum(0),
        "peak_u": np.abs(U).max(0),
        "remaining": 1.0 - ang[-1] / XD_DEG,
        "s": S,
        "t": t,
    }


_CACHE: dict = {}


@pytest.fixture(scope="module")
def run():
    def get(scenario, scheme, literal=False):
        key = (scenario, scheme, literal)
        if key not in _CACHE:
            kw = {"variant": "paper_literal"} if literal else {}
            _CACHE[key] = simulate(scenario, scheme, env_kw=kw, pol_kw=kw)
        return _CACHE[key]

    return get


def _fmt(a) -> str:
    return " / ".join(f"{v:.4g}" for v in np.atleast_1d(a))


# ----------------------------------------------------------------------------- T1 (C1)
@pytest.mark.parametrize("scheme,limit", [(S1, 0.10), (S2, 0.20)])
def test_T1_eso_follows_disturbance(run, scheme, limit):
    r = run("qtr_step", scheme)
    # measured (seed 0): S1 0.054 / 0.044 / 0.044, S2 0.115 / 0.077 / 0.071
    assert np.all(r["eso_ratio"] <= limit), f"ESO error ratio {_fmt(r['eso_ratio'])} > {limit}"
    # measured: S1 1.045 / 1.045 / 1.034, S2 1.029 / 1.018 / 1.022
    assert np.all(r["sigma_peak_ratio"] <= 1.5), f"peak ratio {_fmt(r['sigma_peak_ratio'])}"


# ----------------------------------------------------------------------------- T2 (C4)
@pytest.mark.parametrize("scenario", ["qtr_step", "qtr_step_paper_scale"])
def test_T2_scheme1_smooth_control(run, scenario):
    r1, r2 = run(scenario, S1), run(scenario, S2)
    ratio = r1["tv"] / r2["tv"]
    # measured: qtr_step 0.0060 / 0.0063 / 0.0059; paper scale 0.0059 / 0.0060 / 0.0058
    assert np.all(ratio <= 0.05), f"TV(u) ratio S1/S2 {_fmt(ratio)}"


# ----------------------------------------------------------------------------- T3 (C2)
def test_T3_scheme1_tracks_paper_scale(run):
    r = run("qtr_step_paper_scale", S1)
    # measured: overshoot 0.97 / 0.49 / 1.67 %, t90 3.95 / 4.78 / 3.45 s, late error 0.029 / 0.028 / 0.031 deg
    assert np.all(r["overshoot"] <= 3.0), f"overshoot {_fmt(r['overshoot'])} %"
    assert np.all(r["t90"] <= 6.0), f"t90 {_fmt(r['t90'])} s"
    assert np.all(r["err_late"] <= 0.06), f"max|e| on [10, 20] s {_fmt(r['err_late'])} deg"


# ------------------------------------------------------------------------ T4 (stability)
@pytest.mark.parametrize("scheme,limit", [(S1, 1.5), (S2, 0.5)])
def test_T4_stability_physical_disturbance(run, scheme, limit):
    r = run("qtr_step", scheme)
    assert r["finite"] and not r["terminated"] and r["n"] == 20000
    # measured: peak |u| S1 11.9 / 13.5 / 8.5, S2 13.6 / 13.8 / 10.7 N m
    assert np.all(r["peak_u"] <= 30.0), f"peak |u| {_fmt(r['peak_u'])}"
    # measured: S1 0.37 / 0.77 / 0.98 deg, S2 0.077 / 0.148 / 0.187 deg
    assert np.all(r["err_late"] <= limit), f"max|e| on [10, 20] s {_fmt(r['err_late'])} deg"


# --------------------------------------------------------------- T5 (literal mode crawls)
def test_T5_paper_literal_crawls(run):
    r = run("qtr_step_clean", S1, literal=True)
    assert r["finite"] and not r["terminated"] and r["n"] == 20000
    # measured: 0.767 / 0.860 / 0.962 (spec reference 0.77 / 0.86 / 0.96)
    assert np.all(r["remaining"] >= 0.5), f"remaining fraction {_fmt(r['remaining'])}"
    # the printed g33 makes the yaw command saturate the 50 N m clip (docs/qtr.md#actuator)
    assert r["peak_u"][2] == pytest.approx(50.0)


# --------------------------------------------------------- known gaps (documented, C3/C5)
def test_known_gap_scheme2_reaches_sooner(run):
    """docs/qtr.md#known-reproduction-gaps 'known gaps': opposite to C3, scheme 2's s falls below 10
    % of |s(0)| sooner."""
    def t10(r):
        s = np.abs(r["s"])
        return np.array([r["t"][np.argmax(s[:, c] < 0.1 * s[0, c])] for c in range(3)])

    a, b = t10(run("qtr_step", S1)), t10(run("qtr_step", S2))
    # measured (seed 0): S1 0.058 / 0.047 / 0.069 s, S2 0.022 / 0.027 / 0.017 s
    assert np.all(b < a) and np.all(a < 0.2)


# ----------------------------------------------------------------------------- T6 (formulas)
LAM, LAMD = -0.05, 0.02


@pytest.mark.parametrize("beta,s1,eq1,re1,s2,eq2,re2", [
    (40.0, -0.0529898288, 8.15929248, -0.235206015, -0.0499801636, 7.28191604, -0.899960327),
    (0.025, -0.00128400467, 0.0050995578, -0.0132394888, 0.00172566053, 0.00455119753, 0.803451321),
])
def test_T6_vectors_6_4(beta, s1, eq1, re1, s2, eq2, re2):
    s, h, eq, reach = lfntsm_terms(LAM, LAMD, LFNTSMESOGains(beta=beta))
    assert (s, eq, reach) == pytest.approx((s1, eq1, re1), rel=1e-8)
    assert h == pytest.approx(0.0224265479, rel=1e-8)
    s, eq, reach = fntsm_terms(LAM, LAMD, FNTSMESOGains(beta=beta))
    assert (s, eq, reach) == pytest.approx((s2, eq2, re2), rel=1e-8)


def test_T6_eso_poles():
    p3 = ESOGains(xi=3.0).poles()
    p05 = ESOGains(xi=0.05).poles()
    assert p3 == pytest.approx([-3.004552, -0.164391 + 0.310234j, -0.164391 - 0.310234j], abs=1e-6) or \
        p3 == pytest.approx([-3.004552, -0.164391 - 0.310234j, -0.164391 + 0.310234j], abs=1e-6)
    assert sorted(p05.imag) == pytest.approx([-18.614068, 0.0, 18.614068], abs=1e-6)
    assert p05.real == pytest.approx([-180.273103, -9.863448, -9.863448], abs=1e-6)
    g = ESOGains()
    assert (g.l1, g.l2, g.l3) == pytest.approx((200.0, 4000.0, 80000.0))


@pytest.mark.parametrize("beta", [0.025, 40.0])
@pytest.mark.parametrize("lam0,lamd0,lamdd", [(-0.05, 0.02, 0.3), (0.03, -0.01, -1.2), (0.2, 0.5, 0.7)])
def test_T6_sdot_finite_difference(beta, lam0, lamd0, lamdd):
    """ds/dt = h + (p/beta)|lamd|^(p-1) lamdd (eq. 14) along lam(t) = lam0 + lamd0 t + lamdd t^2 / 2."""
    g = LFNTSMESOGains(beta=beta)

    def s_at(t):
        return lfntsm_terms(lam0 + lamd0 * t + 0.5 * lamdd * t * t, lamd0 + lamdd * t, g)[0]

    hstep = 1e-6
    fd = (s_at(hstep) - s_at(-hstep)) / (2 * hstep)
    _, h, _, _ = lfntsm_terms(lam0, lamd0, g)
    exact = h + (g.p / g.beta) * abs(lamd0) ** (g.p - 1.0) * lamdd
    assert fd == pytest.approx(exact, rel=1e-6)


def test_T6_scheme2_surface_derivative():
    """Scheme 2: the equivalent term cancels the lambdadot part of sdot
    (docs/qtr.md#fntsm-scheme-2)."""
    g = FNTSMESOGains()
    lam0, lamd0 = -0.05, 0.02  # lamdd = 0
    hstep = 1e-6

    def s_at(t):
        return fntsm_terms(lam0 + lamd0 * t, lamd0, g)[0]

    fd = (s_at(hstep) - s_at(-hstep)) / (2 * hstep)
    _, eq, _ = fntsm_terms(lam0, lamd0, g)
    # sdot (lamdd = 0) = lamd (1 + (q/alpha)|lam|^(q-1)) = eq * (p/beta) |lamd|^(p-1)
    assert fd == pytest.approx(eq * (g.p / g.beta) * abs(lamd0) ** (g.p - 1), rel=1e-6)
    assert math.isfinite(eq)
