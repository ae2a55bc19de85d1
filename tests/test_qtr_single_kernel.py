"""The single QTR env's compiled step (smc_gym.dynamics.qtr_kernel.Stepper, issue #22) gives the
pure-Python floats bit for bit: the RK4 of ``rk4(QTRRHS(...).f, ...)`` and info's composite
disturbance ``composite_disturbance(t1, x', u, ...)``, on random states, moments, inertias,
disturbance scales, both forms and both entries; and a whole env run (observations, rewards,
every info value) is the same on the compiled and the pure path, also across a pickle."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import smc_gym  # noqa: F401 - registers the ids
from smc_gym.dynamics import qtr as qd
from smc_gym.dynamics.integrators import rk4

pytest.importorskip("numba")

ID = "smc_gym/QTRAttitude-v0"


@pytest.mark.parametrize("form", qd.FORMS)
@pytest.mark.parametrize("entry", ["torque", "acceleration"])
@pytest.mark.parametrize("n_sub", [1, 3])
def test_stepper_equals_pure_rk4_and_disturbance(form, entry, n_sub):
    from smc_gym.dynamics import qtr_kernel

    rng = np.random.default_rng(7)
    nominal = qd.QTRParams(form=form)
    for _ in range(40):
        true = nominal.scaled(tuple(rng.uniform(0.8, 1.2, 4).tolist())).model
        scale = float(rng.uniform(0.0, 2.0))
        ds, da = (scale, 0.0) if entry == "torque" else (0.0, scale)
        dt = float(rng.choice([0.001, 0.01]))
        x = rng.normal(0.0, [0.5, 5.0, 0.5, 5.0, 0.5, 5.0]).tolist()
        u = rng.uniform(-50.0, 50.0, 3).tolist()
        t0 = float(rng.uniform(0.0, 20.0))
        t1 = t0 + dt
        out = qtr_kernel.Stepper(true, nominal.model, ds, da, dt, n_sub).step(t0, x, u, t1)
        x1 = rk4(qd.QTRRHS(true, ds, da).f, t0, x, u, dt, n_sub)
        d = qd.composite_disturbance(t1, x1, u, true, nominal.model, ds, da)
        assert list(out[:6]) == x1  # bit for bit, not approximately
        assert out[6:] == d


def _run(monkeypatch, mode: str, n: int, kwargs: dict, pickle_at: int | None = None):
    """n steps of random moments from seed 3; every output as float lists."""
    monkeypatch.setenv("SMC_GYM_JIT", mode)
    env = gym.make(ID, **kwargs)
    assert env.unwrapped.jit is (mode == "on")
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(11)
    rec = [obs.tolist(), {k: np.asarray(v).tolist() for k, v in info.items()}]
    for i in range(n):
        if i == pickle_at:
            env = pickle.loads(pickle.dumps(env))
        obs, r, te, tr, info = env.step(rng.uniform(-20.0, 20.0, 3))
        rec.append((obs.tolist(), r, te, tr, {k: np.asarray(v).tolist() for k, v in info.items()}))
        if te or tr:
            break
    return rec, env


@pytest.mark.parametrize("kwargs", [{}, {"scenario": "qtr_train", "disturbance_entry": "acceleration"},
                                    {"variant": "paper_literal"}])
def test_env_run_same_on_compiled_and_pure_path(monkeypatch, kwargs):
    on, env = _run(monkeypatch, "on", 300, kwargs, pickle_at=150)
    off, _ = _run(monkeypatch, "off", 300, kwargs)
    assert len(on) == 302  # obs and info of the reset, then 300 steps
    assert on == off
    # the reported disturbance is the one at (t_(k+1), x(t_(k+1)), u_k), computed afresh too
    e = env.unwrapped
    again = e.composite_disturbance(e.t, list(e._x), list(e._u))
    assert on[-1][4]["disturbance"] == list(again)


def test_disturbance_elsewhere_and_copies(monkeypatch):
    monkeypatch.setenv("SMC_GYM_JIT", "on")
    env = gym.make(ID).unwrapped
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, -2.0, 3.0]))
    x, u, t = env._x, env._u, env.t
    # at any other (t, x, u) the env computes it: not the compiled step's cached value
    other = env._disturbance(t + 0.5, x, u, env._ep, None)
    assert list(other) == list(env.composite_disturbance(t + 0.5, x, u))
    assert list(other) != list(env._disturbance(t, x, u, env._ep, None))
    twin = copy.deepcopy(env)
    a = env.step(np.array([4.0, 0.5, -1.0]))
    b = twin.step(np.array([4.0, 0.5, -1.0]))
    assert a[0].tolist() == b[0].tolist() and a[4]["disturbance"].tolist() == b[4]["disturbance"].tolist()
