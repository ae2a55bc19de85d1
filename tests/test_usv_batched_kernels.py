"""The USV vector env's compiled plant (smc_gym.dynamics.usv_kernel.BatchStepper) gives the numpy
batch path's floats bit for bit: the RK4 and the measured accelerations against ``rk4`` /
``measured_accel`` over ``usv.make_rhs`` on the ARRAY backend, then whole runs of the vector env
(with its batched baseline, autoresets and divergences) and of ``USVFormationResidual-v0``
(SAME_STEP, as PPO runs it) compiled against ``SMC_GYM_JIT=off``, and N single envs."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import usv_edge_scenario

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import usv as dyn
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs.usv_task import measured_accel

pytestmark = pytest.mark.skipif(not jit.available(), reason='numba not installed (pip install "smc-gym[fast]")')

ID = "smc_gym/USVFormation-v0"
RID = "smc_gym/USVFormationResidual-v0"
N = 37  # not a power of two: no accidental stride/shape agreement


# ------------------------------------------------------------------------- the plant kernels
@pytest.mark.parametrize("dmode", [0, 1, 2], ids=["off", "vector", "diag-matrix"])
@pytest.mark.parametrize("shared", [True, False], ids=["shared-t", "per-env-t"])
@pytest.mark.parametrize("n_sub", [1, 10])
def test_batch_stepper_equals_numpy_rk4_and_accel(dmode, shared, n_sub):
    from smc_gym.dynamics import usv_kernel

    rng = np.random.default_rng(11 + dmode)
    n, p = 3, dyn.USVParams()
    ds = rng.uniform(0.0, 2.0, size=N)
    step = usv_kernel.BatchStepper(p, ds, dmode, 0.01, n_sub)
    f_env = dyn.make_rhs(p, ds, dmode, ARRAY, ARRAY, memo=False)  # per-env times
    f_one = dyn.make_rhs(p, ds, dmode, ARRAY, SCALAR, memo=True)  # one float time
    for k in range(8):
        x = rng.normal(size=(6, n, N)) * np.array([30.0, 30.0, 4.0, 3.0, 1.0, 0.5])[:, None, None]
        if k % 4 == 0:
            x[3:] = 0.0  # at rest: exact zeros through the damping products
        u = rng.normal(scale=150.0, size=(3, n, N))
        if shared:
            t = np.full(N, 0.37 * k)
            f, tt = f_one, 0.37 * k
            f_one.cache.clear()
        else:
            t = rng.uniform(0.0, 40.0, size=N)
            f, tt = f_env, t
        got = step.step(t, x, u)
        assert got.shape == (6, n, N)
        np.testing.assert_array_equal(got, np.array(rk4(f, tt, list(x), list(u), 0.01, n_sub)))
        acc = step.accel(t, got, u)
        assert acc.shape == (3, n, N)
        np.testing.assert_array_equal(acc, np.array(measured_accel(f, tt, got, u, ARRAY)))
        ds[rng.integers(N)] = rng.uniform(0.0, 2.0)  # the env redraws in place at a reset: read at each call


def test_batch_stepper_propagates_non_finite_values_without_raising():
    from smc_gym.dynamics import usv_kernel

    x = np.zeros((6, 2, 4))
    x[2, 1, 2] = math.inf  # psi = inf: cos/sin NaN
    x[3, 0, 1] = math.nan
    step = usv_kernel.BatchStepper(dyn.USVParams(), np.ones(4), 1, 0.05, 10)
    y = step.step(np.zeros(4), x, np.zeros((3, 2, 4)))
    fin = np.isfinite(y).all(axis=(0, 1))
    assert fin.tolist() == [True, False, False, True]


# ------------------------------------------------------------------------- whole env runs


def _run_vector(monkeypatch, compiled: bool, policy: str, steps: int, **kw):
    """``steps`` NEXT_STEP steps of 5 envs under the batched ``policy`` plus a seeded perturbation;
    every output and info array of every step, and the number of episode ends."""
    monkeypatch.setenv(jit.ENV_VAR, "on" if compiled else "off")
    venv = gym.make_vec(ID, num_envs=5, vectorization_mode="vector_entry_point", **kw)
    pol = agents.make_policy(policy, venv)
    assert (venv.unwrapped._stepper is not None) is compiled
    rng = np.random.default_rng(2)
    obs, info = venv.reset(seed=9)
    rows, ends = [obs, info["state"], info["acceleration"]], 0
    for _ in range(steps):
        a = pol.act(obs) + rng.normal(scale=20.0, size=(5, venv.single_action_space.shape[0]))
        obs, r, te, tr, info = venv.step(a)
        done = te | tr
        if done.any():
            ends += int(done.sum())
            pol.reset(np.flatnonzero(done))
        rows += [obs, r, te, tr, info["diverged"]]
        rows += [info[k] for k in ("t", "state", "control", "acceleration", "disturbance", "formation_error")]
    return rows, ends


@pytest.mark.parametrize(
    "policy, kw",
    [
        ("usv/asofntsmc", dict(scenario="usv_train", duration=0.3)),
        ("usv/asontsmc", dict(scenario="usv_paper_ex1", duration=0.25, disturbance_scale="random",
                              deltaD_mode="diag-matrix")),
        ("usv/nftsmc39", dict(scenario="usv_triangle3", duration=0.2, substeps=4, dt=0.02)),
        ("usv/asofntsmc", dict(scenario=usv_edge_scenario("usv_edge_batched"), duration=1.0)),
    ],
    ids=["asofntsmc-train", "asontsmc-paper-diag", "nftsmc39-triangle3", "edge-divergence"],
)
def test_vector_env_compiled_equals_numpy(monkeypatch, policy, kw):
    a, ends = _run_vector(monkeypatch, True, policy, 140, **kw)
    b, _ = _run_vector(monkeypatch, False, policy, 140, **kw)
    assert ends >= 5  # several autoresets (restacked leaders, redrawn disturbance scales)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_edge_run_diverges_in_the_compiled_path(monkeypatch):
    """The edge scenario's envs leave the state bounds: the compiled path reports it as the numpy one."""
    monkeypatch.setenv(jit.ENV_VAR, "on")
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point", scenario=usv_edge_scenario("usv_edge_batched"))
    venv.reset(seed=1)
    a = np.zeros((3, venv.single_action_space.shape[0]))
    reasons = set()
    for _ in range(30):
        _, r, te, _, info = venv.step(a)
        if info["diverged"].any():
            reasons |= set(info["termination"][info["_termination"]].tolist())
            assert (r[info["diverged"]] == 0.0).all() and te[info["diverged"]].all()
    assert reasons == {"state_bounds"}


def _run_residual(monkeypatch, compiled: bool, steps: int):
    monkeypatch.setenv(jit.ENV_VAR, "on" if compiled else "off")
    venv = gym.make_vec(RID, num_envs=6, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, scenario="usv_train", duration=0.4)
    rng = np.random.default_rng(0)
    obs, _ = venv.reset(seed=3)
    rows, ends = [obs], 0
    for _ in range(steps):
        obs, r, te, tr, info = venv.step(rng.uniform(-1.0, 1.0, size=(6,) + venv.single_action_space.shape))
        ends += int((te | tr).sum())
        rows += [obs, r, te, tr, info["state"], info["control"], info["acceleration"]]
        if "final_obs" in info:
            rows += [np.stack(list(info["final_obs"][info["_final_obs"]]))]
    return rows, ends


def test_residual_vector_env_compiled_equals_numpy(monkeypatch):
    """USVFormationResidual-v0 as PPO runs it (SAME_STEP, random residuals): compiled plant and
    batched base law give the numpy path's floats through several autoresets."""
    a, ends = _run_residual(monkeypatch, True, 200)
    b, _ = _run_residual(monkeypatch, False, 200)
    assert ends >= 12
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_vector_env_compiled_equals_single_envs(monkeypatch):
    """Env i of the compiled vector env equals a single env seeded seed + i, bit for bit."""
    monkeypatch.setenv(jit.ENV_VAR, "on")
    kw = dict(scenario="usv_train", duration=0.2)
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    rng = np.random.default_rng(4)
    acts = rng.uniform(-300.0, 300.0, size=(25, 3, venv.single_action_space.shape[0]))
    obs, _ = venv.reset(seed=5)
    V = [obs]
    for a in acts:
        V.append(venv.step(a)[0])
    for j in range(3):
        env = gym.make(ID, **kw)
        o, _ = env.reset(seed=5 + j)
        np.testing.assert_array_equal(V[0][j], o)
        done = False
        for k, a in enumerate(acts[:, j]):
            if done:
                o, _ = env.reset()
                done = False
            else:
                o, _, te, tr, _ = env.step(a)
                done = te or tr
            np.testing.assert_array_equal(V[k + 1][j], o)


def test_compiled_vector_env_pickles_and_continues_identically(monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, "on")
    venv = gym.make_vec(ID, num_envs=4, vectorization_mode="vector_entry_point", scenario="usv_train")
    venv.reset(seed=2)
    a = np.full((4, venv.single_action_space.shape[0]), 50.0)
    for _ in range(3):
        venv.step(a)
    clone = pickle.loads(pickle.dumps(venv))
    assert clone.unwrapped._stepper.ds is clone.unwrapped._ds  # still the env's in-place scales
    for _ in range(5):
        x, y = venv.step(a), clone.step(a)
        for p, q in zip(x[:4], y[:4]):
            np.testing.assert_array_equal(p, q)
