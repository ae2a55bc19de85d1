"""Claims C1-C7 of seed 004 (spec cartpole.md section 7) on smc_gym/CartPole-v0.

Samples: after each step k = 0..999 the state at t_(k+1); e = theta - theta_d(t_(k+1)).
Reference run of the spec (and of this implementation, seed 0):
RMS_ss STA 2.3e-6 / 1.2e-5, TSMC 1.9e-3 / 2.3e-3, GFTSMC 2.9e-3 / 6.1e-4 rad;
CI STA 13.8 / 25.8, TSMC 756 / 1134, GFTSMC 67 / 179 N/s.
"""

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401
from smc_gym import metrics
from smc_gym.rollout import rollout

CASES = ("cartpole_paper_case1", "cartpole_paper_case2")
CTRLS = ("cartpole/tsmc", "cartpole/gftsmc", "cartpole/ftsmc_sta")


def _summary(tr):
    t = tr.t[1:]
    e = tr.states[1:, 0] - tr.references[1:, 0]
    ed = tr.states[1:, 1] - tr.observations[1:, 5]
    u = tr.controls[:, 0]
    ss = t >= 5.0 - 1e-9
    return {
        "rms_ss": float(metrics.rms(e[ss])),
        "ci": float(metrics.chattering_index(u, 10.0)),
        "max_du": float(np.max(np.abs(np.diff(u)))),
        "t01": float(metrics.settling_time(t, e, 0.01)),
        "tv_edot": float(metrics.total_variation(ed[ss])),
        "max_u": float(metrics.peak(u)),
        "rms_u": float(metrics.rms(u)),
        "max_theta": float(np.max(np.abs(tr.states[:, 0]))),
        "finite": bool(np.isfinite(tr.states).all() and np.isfinite(tr.controls).all()),
        "steps": tr.n_steps,
        "terminated": tr.terminated,
    }


@pytest.fixture(scope="module")
def runs():
    out = {}
    for case in CASES:
        for name in CTRLS:
            env = gym.make("smc_gym/CartPole-v0", scenario=case)
            out[case, name] = _summary(rollout(env, agents.make_policy(name, env), seed=0))
    return out


@pytest.mark.parametrize("case", CASES)
def test_c1_sta_tracks_better_steady_state(runs, case):
    sta = runs[case, "cartpole/ftsmc_sta"]["rms_ss"]
    other = min(runs[case, "cartpole/tsmc"]["rms_ss"], runs[case, "cartpole/gftsmc"]["rms_ss"])
    assert sta <= 0.1 * other, (sta, other)


@pytest.mark.parametrize("case", CASES)
def test_c2_chattering_reduced(runs, case):
    sta, tsmc, gft = (runs[case, n] for n in ("cartpole/ftsmc_sta", "cartpole/tsmc", "cartpole/gftsmc"))
    assert sta["ci"] <= 0.05 * tsmc["ci"]
    assert sta["ci"] <= 0.3 * gft["ci"]
    assert sta["max_du"] <= 1.0
    assert tsmc["max_du"] >= 5.0


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", CTRLS)
def test_c3_finite_time_convergence(runs, case, name):
    r = runs[case, name]
    assert r["finite"] and not r["terminated"] and r["steps"] == 1000
    assert r["t01"] <= 2.0
    assert r["max_theta"] < np.pi / 2


@pytest.mark.parametrize("case", CASES)
def test_c4_smoother_error_rate(runs, case):
    sta = runs[case, "cartpole/ftsmc_sta"]["tv_edot"]
    other = min(runs[case, "cartpole/tsmc"]["tv_edot"], runs[case, "cartpole/gftsmc"]["tv_edot"])
    assert sta <= 0.3 * other, (sta, other)


def test_c5_control_magnitude_reported(runs):
    """C5 (STA uses a larger control) is informational: not reproduced by the spec; report only."""
    for case in CASES:
        for name in CTRLS:
            r = runs[case, name]
            assert np.isfinite(r["max_u"]) and np.isfinite(r["rms_u"])
    # What does hold here (and contradicts C5): the STA's peak control is the smallest.
    for case in CASES:
        assert runs[case, "cartpole/ftsmc_sta"]["max_u"] <= runs[case, "cartpole/tsmc"]["max_u"]


@pytest.mark.parametrize("name", ("cartpole/tsmc", "cartpole/gftsmc"))
def test_c6_singularity_guard_zero_start(name):
    env = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1_zero_start")
    tr = rollout(env, agents.make_policy(name, env), seed=0)
    assert tr.n_steps == 1000 and not tr.terminated
    assert np.isfinite(tr.controls).all() and np.isfinite(tr.states).all()
    assert np.max(np.abs(tr.controls)) < 50.0


def test_c7_finite_time_bound_eq9():
    """TSMC, nominal plant, no d, case 1, dt = 1 ms: reaching-to-origin time of eq. 9 within 20 %."""
    env = gym.make(
        "smc_gym/CartPole-v0", scenario="cartpole_paper_case1_nominal", dt=0.001, substeps=10,
        disturbance_scale=0.0,
    )
    tr = rollout(env, agents.make_policy("cartpole/tsmc", env), seed=0)
    t = tr.t[1:]
    e = tr.states[1:, 0] - tr.references[1:, 0]
    ed = tr.states[1:, 1] - tr.observations[1:, 5]
    s = ed + np.sign(e) * np.abs(e) ** (5 / 7)
    ir = int(np.flatnonzero(np.abs(s) < 1e-3)[0])
    e_s = abs(e[ir])
    i0 = ir + int(np.flatnonzero(np.abs(e[ir:]) < 1e-4)[0])
    predicted = 3.5 * e_s ** (2 / 7)
    actual = t[i0] - t[ir]
    assert abs(actual - predicted) <= 0.2 * predicted, (actual, predicted, t[ir], e_s)
