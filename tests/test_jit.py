"""The optional compiled kernels (smc_gym.jit: the USV and hover plant steps, the USV and
hover laws through agents.compiled) give the same floats, checks and errors as the
pure-Python path; without numba nothing changes."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import jit
from smc_gym.dynamics import usv as dyn
from smc_gym.dynamics.integrators import make_rk4_array, rk4
from smc_gym.envs import usv_formation_v0
from smc_gym.errors import ConfigError

needs_numba = pytest.mark.skipif(not jit.available(), reason='numba not installed (pip install "smc-gym[fast]")')


# ------------------------------------------------------------------ no numba needed
def test_rk4_array_is_rk4_bit_for_bit_in_plain_python():
    """The array RK4 that numba compiles does rk4's arithmetic in the same order."""
    p = dyn.USVParams()
    q = dyn.model_constants(p, 1.3, 1)

    def f_rows(t, X, U, q):
        out = np.empty_like(X)
        w = dyn.wave(t, q[13], math.sin, math.cos)
        for i in range(X.shape[0]):
            out[i] = dyn.deriv(X[i].tolist(), math.cos(X[i, 2]), math.sin(X[i, 2]), U[i].tolist(), w, q)
        return out

    rng = np.random.default_rng(3)
    X = rng.normal(size=(3, 6))
    U = rng.normal(scale=300.0, size=(3, 3))
    got = make_rk4_array(f_rows)(0.37, X, U, 0.01, 10, q)
    f = dyn.make_rhs(p, 1.3, 1)
    want = [rk4(f, 0.37, X[i].tolist(), U[i].tolist(), 0.01, 10) for i in range(3)]
    np.testing.assert_array_equal(got, np.array(want))


def test_mode_is_validated(monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, "fast please")
    with pytest.raises(ConfigError, match="SMC_GYM_JIT"):
        jit.enabled()
    monkeypatch.setenv(jit.ENV_VAR, "off")
    assert jit.enabled() is False
    assert usv_formation_v0.parallel_env().jit is False


def test_on_without_numba_is_a_clear_error(monkeypatch):
    monkeypatch.setenv(jit.ENV_VAR, "on")
    monkeypatch.setattr(jit, "available", lambda: False)
    with pytest.raises(ConfigError, match=r"smc-gym\[fast\]"):
        usv_formation_v0.parallel_env()
    monkeypatch.setenv(jit.ENV_VAR, "auto")
    assert usv_formation_v0.parallel_env().jit is False  # auto falls back to pure Python


def test_cache_folder_follows_every_compiled_source(tmp_path, monkeypatch):
    """numba checks a cached kernel against its own file only, but the USV kernel inlines the
    plant's equations from usv.py: the cache folder is keyed by all the sources instead."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    h0 = jit.sources_hash([a, b])
    assert jit.sources_hash([b, a]) == h0
    b.write_text("y = 3\n")
    assert jit.sources_hash([a, b]) != h0
    root = jit.PACKAGE.parent
    files = [f.relative_to(root).as_posix() for pat in jit.KERNEL_SOURCES for f in root.glob(pat)]
    assert {"smc_gym/jit.py", "smc_gym/backend.py", "smc_gym/dynamics/usv.py", "smc_gym/dynamics/integrators.py",
            "smc_gym/dynamics/usv_kernel.py", "agents/usv/asofntsmc.py", "agents/usv/common.py",
            "agents/usv/kernel.py", "agents/compiled.py", "agents/hover/common.py", "agents/hover/kernel.py",
            "smc_gym/dynamics/hover.py", "smc_gym/dynamics/hover_kernel.py"} <= set(files)
    jit.cache_dir.cache_clear()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    try:
        d = jit.cache_dir()
        assert d.startswith(str(tmp_path)) and d.endswith(jit.sources_hash([root / f for f in files]))
    finally:
        jit.cache_dir.cache_clear()


def test_import_does_not_import_numba():
    """Importing the packages and making an env loads no numba (the compiled steppers load it at
    the first reset, when the jit is on)."""
    code = (
        "import sys, gymnasium as gym, smc_gym, agents; "
        "e = gym.make('smc_gym/QTRAttitude-v0'); "
        "print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_off_never_imports_numba():
    """SMC_GYM_JIT=off: the envs with kernels and their baselines run without numba."""
    code = (
        "import sys, gymnasium as gym, smc_gym, agents\n"
        "for env_id, name in [('smc_gym/QuanserHover3DOF-v0', 'hover/mstw'), ('smc_gym/USVFormation-v0', 'usv/asofntsmc'),\n"
        "                     ('smc_gym/QTRAttitude-v0', 'qtr/lfntsm_eso'), ('smc_gym/CartPole-v0', 'cartpole/ftsmc_sta')]:\n"
        "    e = gym.make(env_id); o, _ = e.reset(seed=0); p = agents.make_policy(name, e); e.step(p.act(o))\n"
        "v = gym.make_vec('smc_gym/QuanserHover3DOF-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
        "o, _ = v.reset(seed=0); v.step(agents.make_policy('hover/mstw', v).act(o))\n"
        "print('numba' in sys.modules)"
    )
    env = {**os.environ, jit.ENV_VAR: "off"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------- with numba
def _episode(monkeypatch, mode: str, steps: int, **kwargs):
    monkeypatch.setenv(jit.ENV_VAR, mode)
    env = gym.make("smc_gym/USVFormation-v0", **kwargs)
    assert env.unwrapped.par.jit is (mode == "on")
    pol = agents.make_policy("usv/asofntsmc", env)
    assert all((p.compiled() is not None) is (mode == "on") for p in pol.policies)  # the law is compiled too
    rows = []
    for seed in (0, 7):
        obs, info = env.reset(seed=seed)
        pol.reset()
        rows.append((obs, info["state"], info["acceleration"]))
        for _ in range(steps):
            obs, r, te, tr, info = env.step(pol.act(obs))
            rows.append((obs, np.array([r, te, tr]), info["state"], info["acceleration"], info["disturbance"]))
            if te or tr:
                break
    return rows


@needs_numba
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"disturbance_scale": "random", "deltaD_mode": "diag-matrix"}, {"deltaD_mode": "off", "substeps": 3}],
    ids=["paper", "random-ds-diag", "no-deltad-3-substeps"],
)
def test_compiled_step_equals_python_bit_for_bit(monkeypatch, kwargs):
    """Observations, rewards, flags, states, accelerations: identical floats, under the
    baseline in the loop (compiled with the env; its actions depend on every float of the
    observation)."""
    a = _episode(monkeypatch, "on", 300, **kwargs)
    b = _episode(monkeypatch, "off", 300, **kwargs)
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        for xa, xb in zip(ra, rb):
            np.testing.assert_array_equal(xa, xb)


@needs_numba
@pytest.mark.parametrize("what", ["nan", "bounds"])
def test_compiled_divergence_checks_match_python(monkeypatch, what):
    results = []
    for mode in ("on", "off"):
        monkeypatch.setenv(jit.ENV_VAR, mode)
        env = usv_formation_v0.parallel_env()
        env.reset(seed=0)
        env.step({a: np.zeros(3) for a in env.agents})
        if what == "nan":
            env._x[1][4] = float("nan")
        else:
            env._x[0][3] = 1.5e3  # surge speed beyond STATE_BOUNDS (1e3 m/s)
        last = {a: o.copy() for a, o in env._per_agent(env._last_obs).items()}
        obs, rew, term, trunc, infos = env.step({a: np.full(3, 10.0) for a in env.agents})
        assert all(term.values()) and env.agents == []
        for a in obs:
            np.testing.assert_array_equal(obs[a], last[a])
        results.append(infos)
    for a in results[0]:
        assert results[0][a]["termination"] == results[1][a]["termination"] == ("non_finite" if what == "nan" else "state_bounds")
        np.testing.assert_array_equal(results[0][a]["state"], results[1][a]["state"])  # NaN == NaN here


@needs_numba
def test_kernel_stepper_on_lists():
    from smc_gym.dynamics import usv_kernel

    p = dyn.USVParams()
    xs = [[1.0, 2.0, 0.3, 1.0, 0.2, 0.05], [-3.0, 1.0, -0.2, 0.5, -0.1, 0.02]]
    us = [[10.0, 5.0, 1.0], [-100.0, 30.0, -4.0]]
    step = usv_kernel.make_stepper(p, 0.7, 2, 0.01, 10, (1e5, 1e5, 1e6, 1e3, 1e3, 1e3))
    x_new, acc, reason = step(0.57, 0.58, xs, us)
    f = dyn.make_rhs(p, 0.7, 2)
    want = [rk4(f, 0.57, x, u, 0.01, 10) for x, u in zip(xs, us)]
    assert reason is None and x_new == want
    for x, u, a in zip(want, us, acc):
        xd = f(0.58, x, u)
        assert a == dyn.accel(math.cos(x[2]), math.sin(x[2]), xd[3:6], x[3:6])


@needs_numba
@pytest.mark.parametrize("name, gains", [("usv/asofntsmc", {}), ("usv/asontsmc", {}),
                                          ("usv/asofntsmc", {"anti_windup": False, "K1": (3, 2, 1)})])
def test_compiled_law_equals_python_law_bit_for_bit(monkeypatch, name, gains):
    """The follower law compiled as it stands (agents.usv.kernel) returns the Python law's
    floats on random observations and states: every sign of s1, s1dot, s2 (the sig branches),
    zero components, saturated and unsaturated taubar, gains at and below their caps."""
    from smc_gym.backend import SCALAR

    monkeypatch.setenv(jit.ENV_VAR, "on")
    env = gym.make("smc_gym/USVFormation-v0")
    env.reset(seed=0)
    pol = agents.make_policy(name, env, **gains).policies[0]
    assert pol.compiled() is not None
    rng = np.random.default_rng(11)
    n = env.unwrapped.nominal.obs_size
    for k in range(300):
        o = rng.normal(scale=[3.0] * 9 + [1.0] * (n - 9))
        if k % 7 == 0:
            o[rng.integers(0, n, size=5)] = 0.0
        st = np.concatenate([rng.normal(scale=3000.0, size=3), rng.uniform(0.0, 6.0, size=3), [k % 2],
                             rng.normal(size=len(pol.initial_state()) - 7)])
        u_py, s_py = pol.law(o.tolist(), st.tolist(), SCALAR)
        u_c, s_c = pol.compiled()(o, st)
        np.testing.assert_array_equal(u_c, np.array(u_py))
        np.testing.assert_array_equal(s_c, np.array(s_py))


@needs_numba
@pytest.mark.parametrize(
    "scenario, kwargs, name",
    [
        ("hover_track", {}, "hover/mstw"),
        ("hover_mass_manual", {}, "hover/mstw"),  # fixed pushes, the mass attached at 15 s
        ("hover_motor_off", {"action_mode": "voltage"}, "hover/stw"),
        ("hover_train", {"motor_tau": 0.05}, "hover/mstw"),  # random pushes, inertia, scale; motor lag
    ],
)
def test_hover_compiled_step_and_law_equal_python_bit_for_bit(monkeypatch, scenario, kwargs, name):
    """The compiled hover RK4 (smc_gym.dynamics.hover_kernel) and the compiled MSTW/STW law
    (agents.hover.kernel) give the pure-Python floats: observations, rewards, flags, states,
    disturbances and controls over 2000 steps with the baseline in the loop."""
    runs = []
    for mode in ("on", "off"):
        monkeypatch.setenv(jit.ENV_VAR, mode)
        env = gym.make("smc_gym/QuanserHover3DOF-v0", scenario=scenario, **kwargs)
        pol = agents.make_policy(name, env)
        obs, _ = env.reset(seed=3)
        assert (env.unwrapped._stepper is not None) is (mode == "on")
        assert (pol.compiled() is not None) is (mode == "on")
        rows = [obs]
        for _ in range(2000):
            obs, r, te, tr, info = env.step(pol.act(obs))
            rows += [obs, np.array([r, te, tr]), info["state"], info["disturbance"], info["control"]]
            if te or tr:
                break
        runs.append(rows)
    assert len(runs[0]) == len(runs[1]) > 1000
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


@needs_numba
@pytest.mark.parametrize("scenario", ["hover_track", "hover_train", "hover_mass_manual"])
def test_hover_compiled_batch_step_equals_numpy_batch(monkeypatch, scenario):
    """The native vector env's compiled RK4 (hover_kernel.make_batch_stepper) gives the numpy
    path's floats over 2000 steps of 5 envs with the batched baseline, autoresets included
    (hover_train: random starts, pushes, inertia and scale per env, 20 s episodes)."""
    runs = []
    for mode in ("on", "off"):
        monkeypatch.setenv(jit.ENV_VAR, mode)
        env = gym.make_vec("smc_gym/QuanserHover3DOF-v0", num_envs=5, vectorization_mode="vector_entry_point",
                           scenario=scenario, duration=0.6)
        pol = agents.make_policy("hover/mstw", env)
        obs, _ = env.reset(seed=2)
        assert (env._stepper is not None) is (mode == "on")
        rows = [obs]
        for _ in range(2000):
            obs, r, te, tr, info = env.step(pol.act(obs))
            done = te | tr
            if done.any():
                pol.reset(np.flatnonzero(done))
            rows += [obs, r, te, info["state"]]
        runs.append(rows)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


@needs_numba
def test_a_second_process_compiles_nothing():
    """Every kernel is served from numba's disk cache in a new process (none recompiles: a
    compiled closure called from Python would, see integrators.make_rk4_array)."""
    code = (
        "import gymnasium as gym, smc_gym, agents\n"
        "for env_id, name in [('smc_gym/QuanserHover3DOF-v0', 'hover/mstw'), ('smc_gym/USVFormation-v0', 'usv/asofntsmc'),\n"
        "                     ('smc_gym/QTRAttitude-v0', 'qtr/lfntsm_eso'), ('smc_gym/CartPole-v0', 'cartpole/ftsmc_sta')]:\n"
        "    e = gym.make(env_id); o, _ = e.reset(seed=0); p = agents.make_policy(name, e); e.step(p.act(o))\n"
        "v = gym.make_vec('smc_gym/QuanserHover3DOF-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
        "o, _ = v.reset(seed=0); v.step(agents.make_policy('hover/mstw', v).act(o))\n"
    )
    env = {**os.environ, jit.ENV_VAR: "on"}
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)  # fills the cache
    out = subprocess.run([sys.executable, "-c", code], env={**env, "NUMBA_DEBUG_CACHE": "1"}, check=True,
                         capture_output=True, text=True)
    log = out.stdout + out.stderr
    assert "data loaded" in log
    assert "data saved" not in log, [line for line in log.splitlines() if "data saved" in line]


@needs_numba
@pytest.mark.parametrize(
    "env_id, name, kwargs, gains",
    [
        ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", {}, {}),
        ("smc_gym/QTRAttitude-v0", "qtr/lfntsm_eso", {}, {"variant": "paper_literal"}),  # reach_factor "lambda"
        ("smc_gym/QTRAttitude-v0", "qtr/fntsm_eso", {}, {}),
        ("smc_gym/QuanserHover3DOF-v0", "hover/mstw", {}, {"sigma1": 0.7}),
        ("smc_gym/QuanserHover3DOF-v0", "hover/stw", {"action_mode": "voltage"}, {}),
    ],
)
def test_packed_single_env_law_equals_python_law(monkeypatch, env_id, name, kwargs, gains):
    """The QTR and hover laws compiled on one env, their numbers packed in one float array
    (agents.qtr.kernel / agents.hover.kernel ``pack``), return the Python law's floats on
    random observations and states (zeros included), and make_act's state rules hold: a
    caller's state is never written, the policy's own state array is updated in place, every
    control is a new array."""
    from smc_gym.backend import SCALAR

    monkeypatch.setenv(jit.ENV_VAR, "on")
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    pol = agents.make_policy(name, env, **gains)
    act = pol.compiled()
    assert act is not None
    g, m, rest = pol.kernel_args()
    assert pol.kernel_pack(g, m, rest) is not None  # the packed path, not the tuple one
    rng = np.random.default_rng(4)
    n_obs, n_st = env.observation_space.shape[0], len(pol.initial_state())
    for k in range(300):
        o = rng.normal(scale=0.5, size=n_obs)
        st = rng.normal(scale=2.0, size=n_st)
        if k % 5 == 0:
            o[rng.integers(0, n_obs, size=4)] = 0.0
            st[rng.integers(0, n_st, size=2)] = 0.0
        kept = st.copy()
        u_py, s_py = pol.law(o.tolist(), st.tolist(), SCALAR)
        u_c, s_c = act(o, st)
        np.testing.assert_array_equal(st, kept)  # the caller's array is not written
        assert s_c is not st and u_c.shape == (len(u_py),)
        np.testing.assert_array_equal(u_c, np.array(u_py))
        np.testing.assert_array_equal(s_c, np.array(s_py))
        u2, s2 = act(o, s_c)  # given back: the same array, advanced in place
        want_u, want_s = pol.law(o.tolist(), list(s_py), SCALAR)
        assert s2 is s_c and u2 is not u_c
        np.testing.assert_array_equal(u2, np.array(want_u))
        np.testing.assert_array_equal(s2, np.array(want_s))
