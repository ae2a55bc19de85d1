"""smc_gym.metrics and the leaderboard's episode metrics against hand-computed values."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium import spaces

from eval.episodes import episode_metrics
from eval.protocol import EnvProtocol
from smc_gym import metrics as M
from smc_gym.rollout import Trajectory
from smc_gym.scenarios.base import ConstantReference, FixedState, Scenario, SineReference

E = np.array([1.0, -2.0, 3.0])
T3 = np.array([0.0, 1.0, 2.0])


def test_integrals():
    assert M.ise(E, 0.5) == pytest.approx(0.5 * (1 + 4 + 9))
    assert M.iae(E, 0.5) == pytest.approx(0.5 * 6)
    assert M.itae(T3, E, 0.5) == pytest.approx(0.5 * (0 * 1 + 1 * 2 + 2 * 3))
    assert M.mean_square(E) == pytest.approx(14 / 3)
    e2 = np.stack([E, 2 * E], axis=1)
    np.testing.assert_allclose(M.ise(e2, 0.5), [7.0, 28.0])
    np.testing.assert_allclose(M.itae(T3, e2, 1.0), [8.0, 16.0])


def test_rms_windows():
    assert M.rms(E) == pytest.approx(math.sqrt(14 / 3))
    assert M.rms(E, T3, t_from=1.0) == pytest.approx(math.sqrt((4 + 9) / 2))
    assert M.rms(E, T3, t_from=0.0, t_to=2.0) == pytest.approx(math.sqrt((1 + 4) / 2))
    assert math.isnan(M.rms(E, T3, t_from=5.0))


def test_settling_time():
    t = np.arange(5.0)
    assert M.settling_time(t, [1.0, 0.5, 0.2, 0.05, 0.01], 0.1) == 3.0  # first sample after the last > tol
    assert M.settling_time(t, [0.0, 0.05, -0.05, 0.01, 0.0], 0.1) == 0.0
    assert M.settling_time(t, [0.0, 0.0, 0.0, 0.0, 0.5], 0.1) == math.inf
    two = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.3], [0.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(M.settling_time(t, two, 0.1), [1.0, 3.0])


def test_overshoot():
    assert M.overshoot([0.0, 1.2, 1.0], 1.0) == pytest.approx(20.0)
    assert M.overshoot([0.0, -1.5, -1.0], -1.0) == pytest.approx(50.0)
    assert M.overshoot([0.0, 0.9, 1.0], 1.0) == 0.0
    # regulation to 0 from 0.3: it crosses zero by 0.1, a third of the initial distance
    assert M.overshoot([0.3, -0.1, 0.0], 0.0) == pytest.approx(100.0 / 3.0)
    assert np.isnan(M.overshoot([0.0, 0.1, 0.0], 0.0))  # no step: undefined
    y = np.array([[0.0, 0.0], [1.1, 2.5], [1.0, 2.0]])
    np.testing.assert_allclose(M.overshoot(y, np.array([1.0, 2.0])), [10.0, 25.0])


def test_control_metrics():
    u = np.array([0.0, 1.0, -1.0, 2.0])
    assert M.control_energy(u, 0.1) == pytest.approx(0.1 * 6)
    assert M.peak(u) == 2.0
    assert M.total_variation(u) == pytest.approx(1 + 2 + 3)
    assert M.chattering_index(u, 2.0) == pytest.approx(3.0)
    us = np.array([1.0, 0.5, -1.0, 1.0 - 1e-12])
    assert M.time_in_saturation(us, 1.0, 0.1) == pytest.approx(0.3)
    u2 = np.stack([u, -u], axis=1)
    np.testing.assert_allclose(M.total_variation(u2), [6.0, 6.0])
    np.testing.assert_allclose(M.peak(u2), [2.0, 2.0])


# ---------------------------------------------------------- the leaderboard's episode metrics
def _fake(states, refs, controls, dt=0.5, duration=None, terminated=False, n_obs=7):
    K = len(controls)
    duration = duration if duration is not None else K * dt
    traj = Trajectory(
        t=np.arange(K + 1) * dt, states=np.asarray(states, float), references=np.asarray(refs, float),
        observations=np.zeros((K + 1, n_obs)), actions=np.asarray(controls, float),
        controls=np.asarray(controls, float), rewards=np.zeros(K), disturbances=np.zeros((K + 1, 1)),
        terminated=terminated, truncated=not terminated, diverged=False, dt=dt,
    )
    base = SimpleNamespace(position_index=(0,), state_names=("y [rad]", "v [rad/s]"), duration=duration,
                           max_steps=int(round(duration / dt)))
    env = SimpleNamespace(unwrapped=base, action_space=spaces.Box(-2.0, 2.0, (1,)))
    return traj, env


def _proto(**kw):
    base = dict(env_id="x", plant="test", title="t", primary="iae", primary_definition="", primary_unit="rad s",
                paper=(), heldout=(), paper_episodes=1, heldout_episodes=1, quick_duration=1.0, sample="pre",
                ss_from=0.5, settle_tol=0.25)
    base.update(kw)
    return EnvProtocol(**base)


def test_episode_metrics_by_hand():
    # y: 1.0 -> -0.5 -> 0.25 -> 0.0 -> 0.0 regulated to r = 0 (a ConstantReference)
    y = [1.0, -0.5, 0.25, 0.0, 0.0]
    states = [[v, 0.0] for v in y]
    refs = [[0.0]] * 5
    u = [[1.0], [2.0], [-2.0], [0.0]]
    sc = Scenario("s", "test", 2.0, FixedState((1.0, 0.0)), ConstantReference((0.0,)))
    traj, env = _fake(states, refs, u)
    m = episode_metrics(traj, _proto(sample="pre"), env, sc)  # samples t_0..t_3: 1, -0.5, 0.25, 0
    assert m["iae"] == pytest.approx(0.5 * 1.75)
    assert m["ise"] == pytest.approx(0.5 * (1 + 0.25 + 0.0625))
    assert m["mqe"] == pytest.approx((1 + 0.25 + 0.0625) / 4)
    assert m["rms_ss"] == pytest.approx(math.sqrt(0.0625 / 2))  # t >= 1 s: 0.25, 0
    assert m["settling_time"] == pytest.approx(1.0)  # last |e| > 0.25 at t = 0.5, so the next sample
    assert m["overshoot"] == pytest.approx(50.0)  # went 0.5 past 0 from 1.0
    assert m["ci"] == pytest.approx((1 + 4 + 2) / 2.0)
    assert m["energy"] == pytest.approx(0.5 * (1 + 4 + 4))
    assert m["peak_u"] == 2.0
    assert m["sat_time"] == pytest.approx(1.0)  # two steps at the 2.0 limit
    assert m["max_du"] == 4.0
    assert m["success"] == 1.0
    post = episode_metrics(traj, _proto(sample="post"), env, sc)  # t_1..t_4: -0.5, 0.25, 0, 0
    assert post["iae"] == pytest.approx(0.5 * 0.75)


def test_episode_metrics_tracking_and_failure_flags():
    # a sine reference: no overshoot; an early termination is not a success
    sc = Scenario("s", "test", 2.0, FixedState((0.0, 0.0)), SineReference((1.0,), (1.0,)))
    traj, env = _fake([[0.0, 0]] * 3, [[0.1], [0.2], [0.3]], [[0.0], [0.0]], duration=2.0, terminated=True)
    m = episode_metrics(traj, _proto(), env, sc)
    assert m["overshoot"] is None
    assert m["success"] == 0.0
    assert m["iae"] == pytest.approx(0.5 * (0.1 + 0.2))
    assert m["rms_ss"] is None  # the window t >= 1 s was never reached with "pre" samples
