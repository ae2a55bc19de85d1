"""Reproduction tests of the paper's claims (H1-H5 in docs/hover.md#acceptance-tests) and the
robustness events of the long scenarios.

Every (scenario, controller) pair is simulated once (module-scoped fixture) with the default
configuration (dt = 1 ms, encoder quantization, filtered rates, Box clip, +-24 V). Logs follow
docs/hover.md#claims-and-tests: row k = t_k, the true state at t_k (before the plant update),
Theta_d(t_k), the applied voltages V_k, and info["disturbance"] at t_k. Errors in degrees.

Measured on this implementation (deterministic), for the record:
  hover_track MQE (deg^2) MSTW 0.000745/0.000764/0.000168, STW 0.00498/0.00588/0.000993;
  effort 3.08 vs 33.25 V^2; chatter 503 vs 1504 V/s.
  stabilization: settling <= 1.64 s (MSTW), <= 1.75 s (STW); max|e| on [10, 20] s
  <= 0.066 deg (MSTW), <= 0.113 deg (STW); effort 15.6/15.0 vs 70.5/70.2 V^2.
  hover_motor_off max|e| on [10, 30] s: MSTW 0.064/0.149/0.032, STW 0.131/0.574/0.109 deg.
  hover_mass_manual: peak pitch error 11.37 deg (MSTW, back under 1 deg at 18.12 s) vs
  5.70 deg (STW, 16.79 s); [22, 30] s and [50, 60] s below 0.07 deg (MSTW), 0.22 deg (STW).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401

ID = "smc_gym/QuanserHover3DOF-v0"
D = 180.0 / np.pi
CTRL = ("hover/mstw", "hover/stw")


def simulate(scenario: str, policy: str) -> dict:
    env = gym.make(ID, scenario=scenario).unwrapped  # the loop is the env's own step; no wrappers
    pol = agents.make_policy(policy, env)
    obs, info = env.reset(seed=0)
    T, X, R, V, Dist = [], [], [], [], []
    term = False
    while True:
        T.append(info["t"])
        X.append(info["state"])
        R.append(info["reference"])
        Dist.append(info["disturbance"])
        obs, _, term, trunc, info = env.step(pol.act(obs))
        V.append(info["voltage"])
        if term or trunc:
            break
    t = np.array(T)
    x = np.array(X)
    return {
        "t": t, "x": x, "e": (x[:, :3] - np.array(R)) * D, "V": np.array(V), "dist": np.array(Dist),
        "terminated": term, "diverged": info["diverged"],
    }


class _Runs(dict):
    """(scenario, controller) -> logs, each simulated at most once per module, on first use."""

    def __missing__(self, key):
        self[key] = simulate(*key)
        return self[key]


@pytest.fixture(scope="module")
def runs():
    return _Runs()


def window(d, a, b):
    return (d["t"] >= a - 1e-9) & (d["t"] < b - 1e-9)


def mqe(d):
    return (d["e"] ** 2).mean(axis=0)


def effort(d):
    return float((d["V"] ** 2).mean())


def chatter(d):
    n = len(d["t"])
    return float(np.abs(np.diff(d["V"], axis=0)).sum(axis=0).mean() / (n * 0.001))


def maxabs(d, a, b):
    return np.abs(d["e"][window(d, a, b)]).max(axis=0)


# ------------------------------------------------------------------------------ H1, H2 (P2, P3)
def test_h1_tracking_mqe_ordering(runs):
    m, s = mqe(runs["hover_track", "hover/mstw"]), mqe(runs["hover_track", "hover/stw"])
    ratio = s / m
    assert np.all(ratio >= 2.0), f"MQE MSTW {m}, STW {s}, ratio {ratio}"


def test_h2_tracking_effort_and_chatter(runs):
    dm, ds = runs["hover_track", "hover/mstw"], runs["hover_track", "hover/stw"]
    assert effort(dm) <= 0.5 * effort(ds), (effort(dm), effort(ds))
    assert chatter(dm) <= 0.6 * chatter(ds), (chatter(dm), chatter(ds))


# ------------------------------------------------------------------------------------- H3 (P1)
@pytest.mark.parametrize("scenario", ["hover_stab_mstw_ic", "hover_stab_stw_ic"])
@pytest.mark.parametrize("ctrl", CTRL)
def test_h3_stabilization(runs, scenario, ctrl):
    d = runs[scenario, ctrl]
    late = maxabs(d, 3.0, 20.0)
    assert np.all(late < 1.0), f"max|e| on [3, 20] s = {late}"
    assert np.all(maxabs(d, 10.0, 20.0) <= 0.2), maxabs(d, 10.0, 20.0)
    assert not d["terminated"]


@pytest.mark.parametrize("scenario", ["hover_stab_mstw_ic", "hover_stab_stw_ic"])
def test_h3_stabilization_effort(runs, scenario):
    em, es = effort(runs[scenario, "hover/mstw"]), effort(runs[scenario, "hover/stw"])
    assert em < es, (em, es)


# ------------------------------------------------------------------------------------- H4 (P4)
@pytest.mark.parametrize("ctrl", CTRL)
def test_h4_motor_off(runs, ctrl):
    m = maxabs(runs["hover_motor_off", ctrl], 10.0, 30.0)
    assert np.all(m <= 1.0), m
    if ctrl == "hover/mstw":
        assert m[2] < m[1], f"yaw {m[2]} vs pitch {m[1]}"


# ---------------------------------------------------------------------------------- H5 (P5, P6)
@pytest.mark.parametrize("ctrl", CTRL)
def test_h5_mass_and_pushes(runs, ctrl):
    d = runs["hover_mass_manual", ctrl]
    assert not d["terminated"] and not d["diverged"] and len(d["t"]) == 60000
    assert np.abs(d["e"]).max() <= 20.0, np.abs(d["e"]).max(axis=0)
    assert np.all(maxabs(d, 22.0, 30.0) < 1.0), maxabs(d, 22.0, 30.0)
    assert np.all(maxabs(d, 50.0, 60.0) < 1.0), maxabs(d, 50.0, 60.0)


def test_mass_step_is_felt_in_pitch(runs):
    """Report-only numbers of docs/hover.md#claims-and-tests as a loose check: the mass step is a
    pitch event of several deg."""
    for ctrl in CTRL:
        d = runs["hover_mass_manual", ctrl]
        before, after = maxabs(d, 10.0, 15.0), maxabs(d, 15.0, 22.0)
        assert after[1] > 3.0 and after[1] > 10 * before[1], (ctrl, before, after)


# ------------------------------------------------------------- events happen when the scenario says
@pytest.mark.parametrize("ctrl", CTRL)
def test_motor_one_forced_to_zero_only_in_motor_off(runs, ctrl):
    track = runs["hover_track", ctrl]
    assert np.all(track["V"][1:, 0] != 0.0)  # step 0 commands exactly 0 V (zero error)
    off = runs["hover_motor_off", ctrl]
    k10 = 10000
    assert off["t"][k10] == pytest.approx(10.0)
    assert np.all(off["V"][k10:, 0] == 0.0)
    assert np.all(off["V"][1:k10, 0] != 0.0)
    assert np.all(off["V"][k10:, 1:] != 0.0)


@pytest.mark.parametrize("ctrl", CTRL)
def test_mass_and_pushes_only_in_mass_manual(runs, ctrl):
    for s in ("hover_track", "hover_motor_off", "hover_stab_mstw_ic"):
        assert np.all(runs[s, ctrl]["dist"] == 0.0), s
    d = runs["hover_mass_manual", ctrl]
    t, dist = d["t"], d["dist"]
    mass = np.any(dist[:, 3:] != 0.0, axis=1)
    assert not mass[:15000].any() and mass[15000:].all()
    push = np.any(dist[:, :3] != 0.0, axis=1)
    t0s = np.arange(31.0, 44.0, 2.0)  # docs/hover.md#manual-pushes: pulses on [t0, t0 + 1) s
    active = np.any([(t >= a - 1e-9) & (t < a + 1.0 - 1e-9) for a in t0s], axis=0)
    assert not push[~active].any()
    assert push[active & (np.abs(np.sin(np.pi * (t - 31.0))) > 1e-6)].all()
    np.testing.assert_allclose(dist[31500, :3], [0.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(dist[43500, :3], [0.1, 0.1, 0.03], atol=1e-12)
