"""The single cart-pole env's compiled plant step (smc_gym.dynamics.cartpole_kernel.make_stepper,
the batch kernel on a batch of one) gives the floats of the pure-Python RK4 of CartPoleRHS,
and whole episodes through gym.make are the same on both paths; without it nothing changes."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import jit
from smc_gym.dynamics import cartpole as cp
from smc_gym.dynamics.integrators import rk4

ENV_ID = "smc_gym/CartPole-v0"
needs_numba = pytest.mark.skipif(not jit.available(), reason='numba not installed (pip install "smc-gym[fast]")')


@needs_numba
def test_stepper_equals_python_rk4_bit_for_bit():
    """Random states, times, forces, scales and sub-step counts (also a held state, the sign
    changes of theta and thetadot, and a zero force): the same four floats as rk4 of the one
    Python copy of the plant, as a list of Python floats."""
    from smc_gym.dynamics import cartpole_kernel

    p = cp.CartPoleParams()
    rng = np.random.default_rng(22)
    cases = [(0.0, [0.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 10), (0.0, [0.2, 0.0, 0.0, 0.0], 0.0, 1.0, 1.0, 10)]
    for _ in range(100):
        x = (rng.normal(size=4) * [0.5, 2.0, 3.0, 2.0]).tolist()
        cases.append((float(rng.uniform(0, 20)), x, float(rng.uniform(-50, 50)), float(rng.uniform(0, 1.5)),
                      float(rng.uniform(0, 2)), int(rng.integers(1, 13))))
    for t0, x, u, us, ds, n_sub in cases:
        step = cartpole_kernel.make_stepper(p, us, ds, 0.01, n_sub)
        got = step(t0, x, [u])
        want = rk4(cp.make_rhs(p, us, ds), t0, x, [u], 0.01, n_sub)
        assert type(got) is list and all(type(v) is float for v in got)
        assert got == want, (t0, x, u, us, ds, n_sub)
    # the arrays it fills are its own: a second stepper in between changes nothing
    a = cartpole_kernel.make_stepper(p, 1.0, 1.0, 0.01, 10)
    b = cartpole_kernel.make_stepper(p, 0.0, 2.0, 0.01, 10)
    x = [0.3, -1.0, 0.5, 0.1]
    first = a(0.5, x, [10.0])
    b(1.5, [0.1, 0.1, 0.1, 0.1], [-3.0])
    assert a(0.5, x, [10.0]) == first and x == [0.3, -1.0, 0.5, 0.1]


def _episodes(monkeypatch, mode: str, name: str, steps: int, actions=None, **kwargs) -> list:
    monkeypatch.setenv(jit.ENV_VAR, mode)
    env = gym.make(ENV_ID, **kwargs)
    pol = agents.make_policy(name, env)
    rows = []
    for seed in (0, 5):
        obs, info = env.reset(seed=seed)
        assert (env.unwrapped._stepper is not None) is (mode == "on")
        pol.reset()
        rows += [obs, info["state"], info["disturbance"]]
        for k in range(steps):
            a = pol.act(obs) if actions is None else actions[k]
            obs, r, te, tr, info = env.step(a)
            rows += [obs, np.array([r, te, tr, info["t"]]), info["state"], info["control"], info["disturbance"]]
            if te or tr:
                break
    return rows


@needs_numba
@pytest.mark.parametrize(
    "name, kwargs",
    [
        ("cartpole/ftsmc_sta", {}),
        ("cartpole/tsmc", {"scenario": "cartpole_paper_case2_randomized", "uncertainty_scale": "random",
                           "disturbance_scale": "random"}),
        ("cartpole/gftsmc", {"scenario": "cartpole_paper_case1_train", "substeps": 3, "dt": 0.02}),
    ],
    ids=["ftsmc_sta-paper", "tsmc-random-scales", "gftsmc-3-substeps"],
)
def test_compiled_episodes_equal_python(monkeypatch, name, kwargs):
    """Two seeded episodes of 300 control steps with each paper law in the loop (its actions
    depend on every float of the observation): observations, rewards, flags, states, controls
    and disturbances identical on the compiled and pure-Python paths."""
    a = _episodes(monkeypatch, "on", name, 300, **kwargs)
    b = _episodes(monkeypatch, "off", name, 300, **kwargs)
    assert len(a) == len(b) > 1500
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@needs_numba
def test_compiled_fall_ends_the_episode_as_in_python(monkeypatch):
    """Full force until the pole falls (|theta| >= pi/2): the same step, the same last state."""
    push = [np.array([50.0])] * 1000
    a = _episodes(monkeypatch, "on", "cartpole/ftsmc_sta", 1000, actions=push)
    b = _episodes(monkeypatch, "off", "cartpole/ftsmc_sta", 1000, actions=push)
    assert len(a) == len(b) < 2 * (3 + 5 * 1000)  # ended early in both episodes
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    last_theta = a[-3][0]
    assert abs(last_theta) >= math.pi / 2
