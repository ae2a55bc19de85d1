"""Print the QTR reproduction metrics and the known gaps of docs/qtr.md#claims-and-tests.

Not gated by tests: it reruns the four reference cases (qtr_step / qtr_step_paper_scale x
scheme 1 / scheme 2, seed 0, 20 s each, ~10 s in all) and prints per channel (roll / pitch /
yaw) overshoot, late error, ISE, t90, ESO error ratio, TV(u), peak |u|, the time for |s| to
fall below 10 % of |s(0)| (C3) and the late RMS of s.

Usage: ``python scripts/qtr_report.py [--seed 0]``
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401

XD = np.array([3.0, 5.0, 2.0])  # deg


def log_episode(scenario: str, scheme: str, seed: int = 0, env_kw=None, pol_kw=None) -> dict:
    """One episode logged as docs/qtr.md#claims-and-tests says: per step k, the true state x(t_k),
    u_k as applied, sigma_hat after the ESO update of step k, s_k and sigma_true at (t_k, x(t_k),
    u_k). Arrays ``X, U, SH, ST, S`` (one row per step), ``t`` (t_k), ``dt`` and ``terminated``
    (tests/test_qtr_claims.py scores the same log)."""
    env = gym.make("smc_gym/QTRAttitude-v0", scenario=scenario, **(env_kw or {}))
    pol = agents.make_policy(scheme, env, **(pol_kw or {}))
    e = env.unwrapped
    obs, info = env.reset(seed=seed)
    pol.reset()
    X, U, SH, ST, S = [], [], [], [], []
    done = term = False
    while not done:
        x, tk = info["state"], info["t"]
        obs, _, term, trunc, info = env.step(pol.act(obs))
        u = info["control"]
        X.append(x)
        U.append(u)
        SH.append(pol.sigma_hat)
        S.append(pol.sliding_variable)
        ST.append(e.composite_disturbance(tk, x, u)[:3])
        done = term or trunc
    log = dict(zip(("X", "U", "SH", "ST", "S"), map(np.asarray, (X, U, SH, ST, S))))
    return log | {"t": np.arange(len(X)) * e.dt, "dt": e.dt, "terminated": bool(term)}


def episode(scenario: str, scheme: str, seed: int) -> dict:
    g = log_episode(scenario, scheme, seed)
    X, U, SH, ST, S, t = (g[k] for k in ("X", "U", "SH", "ST", "S", "t"))
    ang = np.degrees(X[:, [0, 2, 4]])
    err = ang - XD
    hit = ang >= 0.9 * XD
    w = t >= 2.0
    aS = np.abs(S)
    return {
        "overshoot %": np.maximum(0, ang.max(0) / XD - 1) * 100,
        "max|e| [10,20] s (deg)": np.abs(err[t >= 10]).max(0),
        "ISE (deg^2 s)": (err**2).sum(0) * g["dt"],
        "t90 (s)": [t[np.argmax(hit[:, c])] if hit[:, c].any() else np.inf for c in range(3)],
        "ESO error ratio": np.sqrt(((SH - ST)[w] ** 2).mean(0) / (ST[w] ** 2).mean(0)),
        "TV(u) (N m)": np.abs(np.diff(U, axis=0)).sum(0),
        "peak |u| (N m)": np.abs(U).max(0),
        "t(|s| < 0.1 |s0|) (s)": [t[np.argmax(aS[:, c] < 0.1 * aS[0, c])] for c in range(3)],
        "RMS s on [10,20] s": np.sqrt((S[t >= 10] ** 2).mean(0)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cases = [(sc, sch) for sc in ("qtr_step", "qtr_step_paper_scale") for sch in ("qtr/lfntsm_eso", "qtr/fntsm_eso")]
    res = {c: episode(*c, args.seed) for c in cases}
    for metric in next(iter(res.values())):
        print(metric)
        for c in cases:
            print(f"  {c[0]:22s} {c[1]:16s} " + " / ".join(f"{v:.4g}" for v in res[c][metric]))
    for sc in ("qtr_step", "qtr_step_paper_scale"):
        tv = res[sc, "qtr/lfntsm_eso"]["TV(u) (N m)"] / res[sc, "qtr/fntsm_eso"]["TV(u) (N m)"]
        print(f"TV(u) ratio S1/S2 on {sc}: " + " / ".join(f"{v:.4f}" for v in tv))
    print(
        "Known gaps (docs/qtr.md#known-reproduction-gaps): with Delta M in N m scheme 1 overshoots and has the larger late error;\n"
        "scheme 2's s reaches 10 % of |s(0)| sooner (opposite to C3); C5 is not observable\n"
        "(ln(1 + |lambda|) ~ |lambda| at 3-5 deg); only C4 (smooth u, ~170x lower TV) is robust."
    )


if __name__ == "__main__":
    main()
