"""Claims C1-C7 of seed 004 (docs/cartpole.md#claims-and-tests) on smc_gym/CartPole-v0.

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
N_STEPS = 1000  # 10 s at dt = 0.01 s (docs/cartpole.md#scenarios)
U_MAX = 50.0  # actuator limit (N), docs/cartpole.md#actuator-limit-and-termination, chosen
# Physical bounds for "the simulation stays sane" (C3, C6). The env ends an episode when
# |theta| >= pi/2 or a state turns non-finite, so "no NaN" can never fail on a finished
# episode; these can. Measured (seed 0, all three controllers, both cases):
# max |e| = 0.200 rad (the initial error itself, no overshoot); max |edot| = 0.34 rad/s in
# case 1 and 1.00 rad/s in case 2 (at t = 0 only: the pole starts at rest, thetadot_d(0) = 1);
# max |u| 6.45 / 26.6 N (TSMC; docs/cartpole.md#disturbances-and-uncertainty: "peaks <= 6.5 N (case
# 1) and <= 29.5 N (case 2)"). The cart is not bounded: it runs away by design
# (docs/cartpole.md#disturbances-and-uncertainty: x_c(10 s) = -29 to -167 m).
E_MAX = 0.25  # rad: the initial error (0.2 rad) plus margin
EDOT_MAX = 1.5  # rad/s: the initial edot of case 2 (1.0) plus margin


def stability_problems(tr, e_max: float = E_MAX, edot_max: float = EDOT_MAX, u_max: float = U_MAX) -> list[str]:
    """What is wrong with one episode, as "<check>: <detail>" strings (empty when it is sane).

    * ``duration``: it ran all 1000 steps to truncation (not terminated: fallen pole, and no
      ``info["diverged"]``: a non-finite or out-of-bounds state);
    * ``error bound``: |theta - theta_d| <= e_max and |thetadot - thetadot_d| <= edot_max at
      every sample;
    * ``command limit``: the controller's own command (``tr.actions``, what ``act()``
      returned, before the env clips it to the action Box) stays within |u| <= u_max.
      ``tr.controls`` is the clipped, applied value and can never exceed the limit.
    """
    out = []
    if tr.n_steps != N_STEPS or tr.terminated or tr.diverged or not tr.truncated:
        out.append(f"duration: {tr.n_steps} steps, terminated={tr.terminated}, diverged={tr.diverged}")
    e = np.abs(tr.states[:, 0] - tr.observations[:, 4])
    ed = np.abs(tr.states[:, 1] - tr.observations[:, 5])
    if not (e.max() <= e_max and ed.max() <= edot_max):  # written so that NaN fails too
        out.append(f"error bound: max |e| = {e.max():.3g} rad (<= {e_max}), max |edot| = {ed.max():.3g} rad/s (<= {edot_max})")
    u = np.abs(tr.actions)
    if not u.max() <= u_max:
        out.append(f"command limit: max |u| commanded = {u.max():.3g} N > {u_max} N")
    return out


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
        # C5 reports the controller's own command (before the env's clip)
        "max_u": float(metrics.peak(tr.actions[:, 0])),
        "rms_u": float(metrics.rms(tr.actions[:, 0])),
        "max_theta": float(np.max(np.abs(tr.states[:, 0]))),
        "problems": stability_problems(tr),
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
    # full 10 s, no fall / divergence, errors within E_MAX / EDOT_MAX, command within 50 N
    assert not r["problems"], r["problems"]
    assert r["t01"] <= 2.0
    assert r["max_theta"] < np.pi / 2


@pytest.mark.parametrize("case", CASES)
def test_c4_smoother_error_rate(runs, case):
    sta = runs[case, "cartpole/ftsmc_sta"]["tv_edot"]
    other = min(runs[case, "cartpole/tsmc"]["tv_edot"], runs[case, "cartpole/gftsmc"]["tv_edot"])
    assert sta <= 0.3 * other, (sta, other)


# C5 in docs/cartpole.md#claim-table row: max|u| and RMS(u) (N), case 1 / case 2, of the reference
# run
C5_REFERENCE = {
    "cartpole/ftsmc_sta": ((2.8, 0.85), (18.3, 10.9)),
    "cartpole/gftsmc": ((3.5, 1.00), (19.8, 10.9)),
    "cartpole/tsmc": ((6.5, 4.3), (26.6, 12.5)),
}


def test_c5_control_magnitude_reported(runs):
    """C5 (STA uses a larger control) is informational: not reproduced by the spec; report only.

    The reported numbers are checked against the spec's reference run (measured here, seed 0:
    max|u| STA 2.81 / 18.31, GFTSMC 3.46 / 19.75, TSMC 6.45 / 26.59 N; RMS(u) 0.854 / 10.94,
    0.999 / 10.87, 4.32 / 12.46 N), within 5 % (TSMC chatters: ~1 % floating-point spread,
    docs/cartpole.md#claims-and-tests).
    """
    for i, case in enumerate(CASES):
        for name in CTRLS:
            r = runs[case, name]
            ref_max, ref_rms = C5_REFERENCE[name][i]
            assert abs(r["max_u"] - ref_max) <= 0.05 * ref_max, (case, name, r["max_u"], ref_max)
            assert abs(r["rms_u"] - ref_rms) <= 0.05 * ref_rms, (case, name, r["rms_u"], ref_rms)
    # What does hold here (and contradicts C5): the STA's peak control is the smallest.
    for case in CASES:
        assert runs[case, "cartpole/ftsmc_sta"]["max_u"] <= runs[case, "cartpole/tsmc"]["max_u"]


@pytest.mark.parametrize("name", ("cartpole/tsmc", "cartpole/gftsmc"))
def test_c6_singularity_guard_zero_start(name):
    """C6 in docs/cartpole.md#claim-table: "finish with finite values" (reference max|u| TSMC 5.2 N,
    GFTSMC 1.0 N).

    The env turns a non-finite action into a ValueError and a non-finite state into a
    terminated, diverged episode, so finishing 1000 steps untruncated is the "finite" part;
    the command (before the env's clip) must also stay small: <= 2x the reference peak.
    Measured: 5.15 N (TSMC), 0.97 N (GFTSMC). Without the guard the rollout raises
    (test_c6_guard_off_crashes).
    """
    env = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1_zero_start")
    tr = rollout(env, agents.make_policy(name, env), seed=0)
    u_ref = {"cartpole/tsmc": 5.2, "cartpole/gftsmc": 1.0}[name]
    problems = stability_problems(tr, u_max=2.0 * u_ref)
    assert not problems, problems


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


# ------------------------------------------- the checks above can fail: broken controllers
class _Scaled:
    """A deliberately broken controller for the tests below: the real one's command times k."""

    def __init__(self, policy, k: float) -> None:
        self.policy, self.k = policy, k

    def reset(self) -> None:
        self.policy.reset()

    def act(self, obs):
        return self.k * self.policy.act(obs)


# (case, controller, gains, output factor, the check that must report it). Measured:
# wrong sign (k = -1): the pole falls at step 37 (TSMC) / 36 (STA); beta = -1 (a wrong-sign
# surface gain): falls at step 177; gamma = 100: command 78 N, clipped to 50 N, the episode
# runs to the end; k = 20 in case 2: command 185 N and |e| reaches 0.65 rad without a fall.
BROKEN = [
    ("cartpole_paper_case1", "cartpole/tsmc", {}, -1.0, "duration"),
    ("cartpole_paper_case1", "cartpole/ftsmc_sta", {}, -1.0, "duration"),
    ("cartpole_paper_case1", "cartpole/tsmc", {"beta": -1.0}, 1.0, "duration"),
    ("cartpole_paper_case1", "cartpole/tsmc", {"gamma": 100.0}, 1.0, "command limit"),
    ("cartpole_paper_case1", "cartpole/ftsmc_sta", {"k1": 200.0}, 1.0, "command limit"),
    ("cartpole_paper_case2", "cartpole/tsmc", {}, 20.0, "error bound"),
]


@pytest.mark.parametrize("case,name,gains,k,check", BROKEN)
def test_stability_checks_detect_broken_controllers(case, name, gains, k, check):
    env = gym.make("smc_gym/CartPole-v0", scenario=case)
    tr = rollout(env, _Scaled(agents.make_policy(name, env, **gains), k), seed=0)
    problems = stability_problems(tr)
    assert any(p.startswith(check) for p in problems), problems
    # the replaced check ("no NaN or inf" on what the env recorded) passes on all of them
    assert np.isfinite(tr.states).all() and np.isfinite(tr.controls).all()
    assert np.abs(tr.controls).max() <= U_MAX


@pytest.mark.parametrize("name", ("cartpole/tsmc", "cartpole/gftsmc"))
def test_c6_guard_off_crashes(name):
    """C6 can fail: without the singularity guard (eps_e = 0), |e|^(q/p-1) at e = 0 raises in
    the pure-Python law (ZeroDivisionError); an inf/NaN command would be the env's ValueError."""
    env = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1_zero_start")
    with pytest.raises((ZeroDivisionError, ValueError)):
        rollout(env, agents.make_policy(name, env, eps_e=0.0), seed=0)


@pytest.mark.parametrize("name", ("cartpole/tsmc", "cartpole/gftsmc"))
def test_c6_command_bound_detects_scaled_gain(name):
    """The C6 command bound (2x the reference peak) catches a switching gain 5x too large."""
    env = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1_zero_start")
    gains = {"cartpole/tsmc": {"gamma": 25.0}, "cartpole/gftsmc": {"l_d": 5.5}}[name]
    tr = rollout(env, agents.make_policy(name, env, **gains), seed=0)
    u_ref = {"cartpole/tsmc": 5.2, "cartpole/gftsmc": 1.0}[name]
    problems = stability_problems(tr, u_max=2.0 * u_ref)
    assert any(p.startswith("command limit") for p in problems), problems


def test_c5_reference_check_detects_scaled_command():
    """C5's reference comparison catches a command 10 % too large."""
    env = gym.make("smc_gym/CartPole-v0", scenario="cartpole_paper_case1")
    tr = rollout(env, _Scaled(agents.make_policy("cartpole/gftsmc", env), 1.1), seed=0)
    ref_max, ref_rms = C5_REFERENCE["cartpole/gftsmc"][0]
    assert abs(metrics.peak(tr.actions[:, 0]) - ref_max) > 0.05 * ref_max
