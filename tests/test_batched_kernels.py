"""The compiled batched kernels (numba) give the numpy batch path's floats bit for bit:
the QTR and cart-pole plant RK4 (smc_gym.dynamics.qtr_kernel, cartpole_kernel) against
``rk4`` on the ARRAY backend, the generic batched ``kernel_law`` driver
(agents.compiled.make_batch_act: the QTR LFNTSM/FNTSM schemes, hover MSTW/STW) against the
batched policies' numpy ``law``, and whole native vector-env runs with ``SMC_GYM_JIT=on``
(the env's ``_make_batch_stepper`` and the policy's ``compiled()``, as the library wires them)
against ``off``, autoresets included; the compiled envs and policies still pickle."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from agents import compiled
from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import cartpole as cp
from smc_gym.dynamics import qtr as qd
from smc_gym.dynamics.integrators import rk4

pytestmark = pytest.mark.skipif(not jit.available(), reason='numba not installed (pip install "smc-gym[fast]")')

N = 37  # not a power of two: no accidental stride/shape agreement


def _times(rng, shared: bool):
    return 0.731 if shared else rng.uniform(0.0, 20.0, size=N)


# ------------------------------------------------------------------------ plant steppers
@pytest.mark.parametrize("form", qd.FORMS)
@pytest.mark.parametrize("entry", ["torque", "acceleration"])
@pytest.mark.parametrize("shared", [True, False], ids=["shared-t", "per-env-t"])
@pytest.mark.parametrize("n_sub", [1, 3])
def test_qtr_batch_stepper_equals_numpy_rk4(form, entry, shared, n_sub):
    from smc_gym.dynamics import qtr_kernel

    rng = np.random.default_rng(5)
    nom = qd.QTRParams(form=form)
    s = rng.uniform(0.88, 1.12, size=(4, N))
    model = qd.model_of(nom.Ixx * s[0], nom.Iyy * s[1], nom.Izz * s[2], nom.Ixz * s[3], form)
    scale = rng.uniform(0.0, 2.0, size=N)
    ds, da = (scale, 0.0) if entry == "torque" else (0.0, scale)
    step = qtr_kernel.make_batch_stepper(model, ds, da, N, 0.001, n_sub)
    f = qd.QTRRHS(model, ds, da, ARRAY).f
    for k in range(20):
        X = rng.normal(scale=[0.5, 5.0, 0.5, 5.0, 0.5, 5.0], size=(N, 6)).T.copy()
        if k % 4 == 0:
            X[:, :5] = 0.0  # at rest: exact zeros through the rate products
        u = list(rng.normal(scale=30.0, size=(3, N)))
        t = _times(rng, shared)
        got = step(t, X, u)
        want = np.array(rk4(f, t, list(X), u, 0.001, n_sub))
        assert got.shape == (6, N)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("shared", [True, False], ids=["shared-t", "per-env-t"])
def test_cartpole_batch_stepper_equals_numpy_rk4(shared):
    from smc_gym.dynamics import cartpole_kernel

    rng = np.random.default_rng(8)
    p = cp.CartPoleParams()
    us, ds = rng.uniform(0.0, 1.5, size=N), rng.uniform(0.0, 2.0, size=N)
    step = cartpole_kernel.make_batch_stepper(p, us, ds, N, 0.01, 10)
    f = cp.make_rhs(p, us, ds, ARRAY)
    for _ in range(10):
        X = rng.normal(scale=[1.0, 3.0, 5.0, 2.0], size=(N, 4)).T.copy()
        u = [rng.normal(scale=20.0, size=N)]
        t = _times(rng, shared)
        np.testing.assert_array_equal(step(t, X, u), np.array(rk4(f, t, list(X), u, 0.01, 10)))
    # the same scales for every env (floats) give the same floats too
    step = cartpole_kernel.make_batch_stepper(p, 1.0, 1.0, N, 0.01, 10)
    f = cp.make_rhs(p, 1.0, 1.0, ARRAY)
    np.testing.assert_array_equal(step(0.3, X, u), np.array(rk4(f, 0.3, list(X), u, 0.01, 10)))


# -------------------------------------------------------------------- the batched laws
def _numpy_twin(monkeypatch, name, venv, **kwargs):
    """The same policy on the numpy path (SMC_GYM_JIT=off): no kernel."""
    monkeypatch.setenv(jit.ENV_VAR, "off")
    ref = agents.make_policy(name, venv, **kwargs)
    assert ref.compiled() is None
    monkeypatch.setenv(jit.ENV_VAR, "on")
    return ref


@pytest.mark.parametrize("name, kwargs", [("qtr/lfntsm_eso", {}), ("qtr/lfntsm_eso", {"variant": "paper_literal"}),
                                          ("qtr/lfntsm_eso", {"reach_factor": "lambda", "eps2": 0.0}),
                                          ("qtr/fntsm_eso", {})],
                         ids=["lfntsm", "lfntsm-paper-literal", "lfntsm-reach-lambda", "fntsm"])
@pytest.mark.parametrize("dynamics", qd.FORMS)
def test_qtr_batch_law_equals_numpy_law(monkeypatch, name, kwargs, dynamics):
    """Random observations and states: every sign of lambda, lambdadot and s (the sig
    branches), exact zeros (lambda = lambdadot = 0), large and small errors; the compiled
    batch (``compiled()``, what ``act`` runs) against the numpy ``act``."""
    monkeypatch.setenv(jit.ENV_VAR, "on")
    venv = gym.make_vec("smc_gym/QTRAttitude-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        dynamics=dynamics)
    venv.reset(seed=0)
    ref = _numpy_twin(monkeypatch, name, venv, **kwargs)
    pol = agents.make_policy(name, venv, **kwargs)
    assert pol.compiled() is not None
    rng = np.random.default_rng(13)
    scales = [0.5] * 9 + [2.0] * 3 + [40.0] * 3
    for k in range(60):
        o = rng.normal(size=(N, 15)) * scales
        st = [rng.normal(scale=sc, size=N) for sc in [0.5, 3, 0.5, 3, 0.5, 3, 50, 50, 50, 1, 1, 1]]
        if k % 3 == 0:
            o[:, rng.integers(0, 15, size=4)] = 0.0
            # y = x1_hat = x_d and x2_hat = 0: the ESO leaves x1_hat, so lambda = 0 exactly (sign(0) = 0)
            o[:9, 3] = o[:9, 0]
            st[0][:9], st[1][:9] = o[:9, 0], 0.0
        ref.state, pol.state = [a.copy() for a in st], [a.copy() for a in st]
        u_ref = ref.act(o)
        u = pol.act(o)
        assert u.shape == (N, 3)
        np.testing.assert_array_equal(u, u_ref)
        assert len(pol.state) == 12
        for a, b in zip(pol.state, ref.state):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pol.sigma_hat, ref.sigma_hat)  # the read-outs see the kernel's state
    pol.reset([0, 5])  # reset(indices) on the kernel's state components
    assert all(a[0] == 0.0 and a[5] == 0.0 for a in pol.state) and pol.state[0][1] == ref.state[0][1]


@pytest.mark.parametrize("name, kwargs", [("hover/mstw", {}), ("hover/stw", {"action_mode": "voltage"})])
def test_batched_kernel_law_equals_python_law(name, kwargs):
    """The generic batched driver (agents.compiled.make_batch_act) on the hover MSTW/STW laws,
    torque and voltage outputs: row i is the pure law on env i's floats (SCALAR, the single-env
    path, which the compiled single-env law matches too), and for MSTW also the numpy batch
    path. STW's sig(s)^0.5 is the exception there: numpy computes ``|s| ** 0.5`` as sqrt, which
    differs from pow(|s|, 0.5) in the last bit for ~0.1 % of the values, so the numpy batch and
    the single env differ already, and STW's ``batch_kernel()`` is None (its batch stays numpy)."""
    venv = gym.make_vec("smc_gym/QuanserHover3DOF-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = venv.reset(seed=1)
    ref, pol = agents.make_policy(name, venv), agents.make_policy(name, venv)
    assert (pol.batch_kernel() is None) is (name == "hover/stw")
    act = compiled.make_batch_act(pol)
    rng = np.random.default_rng(2)
    for k in range(40):
        o = obs + rng.normal(scale=0.3, size=obs.shape)
        if k % 4 == 0:
            o[:5] = obs[:5]  # at the reset observation: zero errors
        st = [rng.normal(size=N) for _ in ref.state]
        u, pol.state = act(o, st)
        for i in range(N):
            u_i, s_i = ref.law(o[i].tolist(), [float(a[i]) for a in st], SCALAR)
            np.testing.assert_array_equal(u[i], np.array(u_i))
            np.testing.assert_array_equal([a[i] for a in pol.state], s_i)
        if name == "hover/mstw":
            ref.state = [a.copy() for a in st]
            np.testing.assert_array_equal(u, ref.act(o))


def test_batch_act_needs_a_batched_policy_and_a_kernel_law(monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, "on")
    env = gym.make("smc_gym/QTRAttitude-v0")
    with pytest.raises(TypeError, match="batch of envs"):
        compiled.make_batch_act(agents.make_policy("qtr/lfntsm_eso", env))
    venv = gym.make_vec("smc_gym/CartPole-v0", num_envs=2, vectorization_mode="vector_entry_point")
    pol = agents.make_policy("cartpole/ftsmc_sta", venv)  # no kernel_law: the numpy batch
    assert pol.batch_kernel() is None and pol.compiled() is None


# ------------------------------------------------------------------ whole vector-env runs
def _run(monkeypatch, env_id, name, compiled, steps, **kwargs):
    """(observations, rewards, flags, states, disturbances of every step, episodes ended)."""
    monkeypatch.setenv(jit.ENV_VAR, "on" if compiled else "off")  # "off": numpy everywhere (hover's own kernel too)
    venv = gym.make_vec(env_id, num_envs=5, vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = venv.reset(seed=4)
    pol = agents.make_policy(name, venv)
    if compiled and name != "cartpole/ftsmc_sta":  # a kernel_law: the batched law runs compiled too
        assert pol.compiled() is not None
    rows, ends = [obs], 0
    for _ in range(steps):
        obs, r, te, tr, info = venv.step(pol.act(obs))
        done = te | tr
        if done.any():
            ends += int(done.sum())
            pol.reset(np.flatnonzero(done))
        rows += [obs, r, te, tr, info["state"], info["disturbance"]]
    assert (venv._stepper is not None) is compiled
    return rows, ends


@pytest.mark.parametrize(
    "env_id, name, kwargs",
    [
        ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", {"scenario": "qtr_train", "duration": 0.5}),
        ("smc_gym/QTRAttitude-v0", "qtr/fntsm_eso", {"disturbance_entry": "acceleration", "duration": 0.3}),
        ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", {"variant": "paper_literal", "torque_limit": math.inf,
                                                       "duration": 0.4}),
        ("smc_gym/CartPole-v0", "cartpole/ftsmc_sta", {"uncertainty_scale": "random", "disturbance_scale": "random",
                                                       "duration": 1.5}),
        ("smc_gym/QuanserHover3DOF-v0", "hover/mstw", {"scenario": "hover_train", "duration": 0.6}),
    ],
    ids=["qtr-train", "qtr-accel-fntsm", "qtr-literal", "cartpole-random", "hover-train-batched-law"],
)
def test_vector_env_with_kernels_equals_numpy(monkeypatch, env_id, name, kwargs):
    """1500 steps of 5 envs with the batched baseline: observations, rewards, flags, states and
    disturbances identical, across several autoresets (restacked episodes)."""
    a, ends = _run(monkeypatch, env_id, name, True, 1500, **kwargs)
    b, _ = _run(monkeypatch, env_id, name, False, 1500, **kwargs)
    assert ends >= 10
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("env_id, name", [("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso"),
                                          ("smc_gym/CartPole-v0", "cartpole/ftsmc_sta")])
def test_compiled_vector_env_and_policy_pickle(monkeypatch, env_id, name):
    """A vector env holding a compiled stepper and a policy holding a compiled batched law
    pickle and deep-copy mid-episode, and the copies go on with the original's floats."""
    import copy
    import pickle

    monkeypatch.setenv(jit.ENV_VAR, "on")
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", duration=0.3)
    obs, _ = venv.reset(seed=2)
    pol = agents.make_policy(name, venv)
    for _ in range(20):
        obs, *_ = venv.step(pol.act(obs))
    assert venv.unwrapped._stepper is not None
    for dup in (lambda x: pickle.loads(pickle.dumps(x)), copy.deepcopy):
        v2, p2 = dup((venv, pol))
        assert v2.unwrapped._stepper is not None
        o1, o2 = obs, obs.copy()
        for _ in range(20):
            o1, o2 = venv.step(pol.act(o1))[0], v2.step(p2.act(o2))[0]
        assert (p2.compiled() is not None) is (pol.compiled() is not None) is (name != "cartpole/ftsmc_sta")
        np.testing.assert_array_equal(o1, o2)
        obs = o1
